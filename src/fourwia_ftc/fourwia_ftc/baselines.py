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

from .config import ControllerConfig

try:  # the plant package's own speed-following driver, so both baselines are the same car
    from fourwia_plant.sim import speed_following_torques as _plant_driver
except ImportError:  # pragma: no cover - fourwia_plant is a dependency; keep a local fallback
    _plant_driver = None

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
    speed error). Uses fourwia_plant.sim.speed_following_torques (with K_p * M as its gain in
    N per m/s) when that exists, the same formula locally otherwise.

    :param params: nominal VehicleParams
    :param config: ControllerConfig (driver_speed_gain_1ps)
    """

    def __init__(self, params, config: ControllerConfig) -> None:
        self.params = params
        self.m = float(params.mass_kg)
        self.r = float(params.r_eff_m)
        self.k0 = float(params.k0)
        self.c_drag = float(params.aero_drag_coeff)
        self.roll_a = float(params.roll_a)
        self.roll_b = float(params.roll_b)
        self.g = float(getattr(params, 'g_mps2', getattr(params, 'g', 9.81)))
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
        if _plant_driver is not None:
            return float(_plant_driver(desired_speed_mps, vx_mps, self.params,
                                       desired_accel_mps2, self.kp * self.m)[0])
        f_res = (self.c_drag * vx_mps * abs(vx_mps)
                 + self.m * self.g * (self.roll_a + self.roll_b * vx_mps * vx_mps))
        f_total = self.m * (desired_accel_mps2 + self.kp * (desired_speed_mps - vx_mps)) + f_res
        return f_total * self.r / (4.0 * self.k0)
