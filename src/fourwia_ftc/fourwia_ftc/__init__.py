"""fourwia_ftc: fault-tolerant control of a 4WIA electric vehicle (paper Sec. 4), pure Python."""

from .allocation import AllocationResult, ControlAllocator
from .baselines import SpeedFollowingDriver
from .config import MODES, ControllerConfig, load_controller_config
from .controller import ControlOutput, FaultTolerantController
from .reference import ReferenceModel
from .smc import SlidingModeController, VehicleTerms

__all__ = [
    'AllocationResult', 'ControlAllocator', 'ControlOutput', 'ControllerConfig',
    'FaultTolerantController', 'MODES', 'ReferenceModel', 'SlidingModeController',
    'SpeedFollowingDriver', 'VehicleTerms', 'load_controller_config',
]
