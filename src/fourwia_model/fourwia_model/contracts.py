"""The contract types the onboard cores exchange: one sensor sample, one diagnosis sample.

The simulator produces SensorSample, the ROS glue decodes it from messages, the diagnosis and the
controller consume it; the diagnosis produces DiagnosisOutput, the controller consumes it. Both
live here so that neither package imports the other (SI units, wheel order fl, fr, rl, rr).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

__all__ = ['DiagnosisOutput', 'SensorSample']


@dataclass
class SensorSample:
    """One set of measurements (SI).

    :param t_s: sample time, s.
    :param omega_radps: wheel speeds [4], rad/s.
    :param vx_mps: longitudinal speed, m/s.
    :param vy_mps: lateral speed, m/s.
    :param yaw_rate_radps: yaw rate, rad/s.
    :param ax_mps2: longitudinal acceleration, m/s^2.
    :param ay_mps2: lateral acceleration, m/s^2.
    :param delta_rad: front road-wheel angle, rad.
    :param x_m: global x, m.
    :param y_m: global y, m.
    :param psi_rad: heading, rad.
    :param applied_torque_nm: the torque setpoint [4] the actuators executed over the period
        ending at ``t_s``, N m: k0 times the control signal the motor drivers applied (after
        their clipping, a held command or a safe ramp), not the true torque of a faulty motor.
        The diagnosis takes its u from here (u = T / k0). None: not reported; NaN in a wheel:
        not known (e.g. a CAN status frame naming a command the bridge does not know).
    """

    t_s: float
    omega_radps: np.ndarray = field(default_factory=lambda: np.zeros(4))
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    ax_mps2: float = 0.0
    ay_mps2: float = 0.0
    delta_rad: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    psi_rad: float = 0.0
    applied_torque_nm: np.ndarray | None = None


@dataclass
class DiagnosisOutput:
    """One diagnosis sample; arrays are shape (4,) in wheel order fl, fr, rl, rr.

    Contract fields first, then extras (this package's additions).
    """

    t_s: float
    mu_hat: np.ndarray            # friction estimate per wheel, eq. 24 (-)
    k_hat: np.ndarray             # motor gain estimate, eq. 33, low-passed (N m per unit u)
    phi_nm: np.ndarray            # adaptive term of eq. 13/17 (N m)
    e_k: np.ndarray               # normalised gain error, eq. 34 (-)
    threshold: np.ndarray         # 2 R d0 / |T0|, eq. 36 (-); inf when T0 = 0
    faulty: np.ndarray            # bool: fault flag (debounced, latched)
    excited: np.ndarray           # bool: False = 'cannot tell'
    omega_hat_radps: np.ndarray   # observer wheel speed, eq. 13 (rad/s)
    isolated_wheel: int           # index 0..3 of the isolated wheel, -1 if none
    detection_time_s: float       # time the isolated wheel's flag was raised, nan if none
    # extras
    mu_bar: float = math.nan      # friction used in eq. 33 (-)
    reference_wheel: int = -1     # wheel that gave mu_bar
    exceeding: np.ndarray | None = None      # bool: passed the debounce (flagged or not)
    detectability: np.ndarray | None = None  # 4 R d0 / |T0|, eq. 39 (-)
    omega_dot_hat_radps2: np.ndarray | None = None  # observer angular acceleration (rad/s^2)
    slip: np.ndarray | None = None           # filtered slip ratio fed to the tire model (-)
    residual_nm: np.ndarray | None = None    # decision residual (k_hat - k0) u after rejection
    decision_ratio: np.ndarray | None = None  # |residual| / (2 R d0): > 1 exceeds eq. 36
    stiffness_factor: float = 1.0            # common tire-stiffness factor kappa (-)
    mu_sensitivity_nm: np.ndarray | None = None  # R dFx/dmu per wheel (N m per unit mu)
    mu_observable: np.ndarray | None = None  # bool: mu_hat is backed by enough slip
    sensor_fault: np.ndarray | None = None   # bool: wheel-speed sensor fault found (latched)
    sensor_fault_kind: list | None = None    # per wheel '' or 'step', 'frozen', 'implausible'
    sensor_fault_time_s: np.ndarray | None = None  # when it was found, nan if not
