"""Baselines for comparison with the fault-tolerant controller.

* ``open-loop``: the paper's "uncontrolled vehicle": the torques a speed-following driver gives,
  split equally over the four wheels, no yaw control, no reallocation after a fault.
* ``no-reconfig``: the sliding-mode controller and the allocation of the full method, but B keeps
  the nominal gains whatever the diagnosis says.
* ``ftc``: the full method (B from the diagnosis gain estimates once a fault is flagged).

The modes are selected by FaultTolerantController(mode=...); this module holds the driver.
"""

from __future__ import annotations

import math

from fourwia_model.actuators import speed_following_torques

from .config import ControllerConfig

MODE_DESCRIPTIONS = {
    'ftc': 'sliding-mode control + OSQP allocation, B from the diagnosis gain estimates',
    'no-reconfig': 'sliding-mode control + OSQP allocation, B with nominal gains always',
    'open-loop': 'speed-following driver torques split equally, no yaw control',
}


class SpeedFollowingDriver:
    """Accelerator-pedal driver: a total torque that follows the desired speed, split equally.

    Total longitudinal force = M (dv_d/dt + K_p (v_d - v_x)) + drag + rolling resistance, all from
    nominal parameters; each wheel gets a quarter of the torque R_eff * F / 4 as the control signal
    u = T / k0 (the driver neither knows about nor compensates a fault other than through the
    speed error). The formula is fourwia_model.actuators.speed_following_torques (K_p * M as its
    gain in N per m/s), the same one the simulator's uncontrolled runs use.

    :param params: nominal VehicleParams
    :param config: ControllerConfig (driver_speed_gain_1ps)
    """

    def __init__(self, params, config: ControllerConfig) -> None:
        self.params = params
        self.m = float(params.mass_kg)
        self.kp = float(config.driver_speed_gain_1ps)
        if not (math.isfinite(self.kp) and self.kp >= 0.0):
            raise ValueError(f'driver_speed_gain_1ps must be >= 0, got {self.kp!r}')

    def control_signal(self, vx_mps: float, desired_speed_mps: float,
                       desired_accel_mps2: float) -> float:
        """Control signal per wheel (same for all four), before clipping to the motor limits.

        :param vx_mps: measured speed, m/s
        :param desired_speed_mps: desired speed, m/s
        :param desired_accel_mps2: derivative of the desired speed, m/s^2
        """
        return float(speed_following_torques(desired_speed_mps, vx_mps, self.params,
                                             desired_accel_mps2, self.kp * self.m)[0])
