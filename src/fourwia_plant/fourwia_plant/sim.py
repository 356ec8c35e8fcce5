"""In-process plant simulation: vehicle + motors + faults + sensors + scenario driver.

Typical closed loop (the controller sees only samples, commands and nominal parameters)::

    sim = PlantSim(load_scenario('j-turn'))
    sample = sim.reset()
    while sim.t_s < sim.scenario.duration_s:
        v_des, delta = sim.driver_reference(sample.t_s)
        u = controller(sample, v_des, delta)
        sample = sim.step(u)        # u held for one control period (integration substeps inside)

The road-wheel angle applied during a period is the scenario steering at the period start plus the
driver's corrective steering (eq. 47) computed from the state at the period start; the steering
feeds the plant directly (the controller only allocates torques, as in the paper).
"""

import dataclasses
from typing import Any, Callable, Dict

import numpy as np

from fourwia_model.actuators import (
    SPEED_KP_N_PER_MPS,
    clip_u,
    speed_following_torques,
    u_to_torque,
)
from fourwia_model.contracts import SensorSample
from fourwia_model.params import VehicleParams, load_vehicle_params, with_overrides
from fourwia_model.tire import TireModel, load_tire_model

from .driver import CorrectiveDriver
from .mismatch import SensorFaultInjector, parse_sensor_faults
from .motors import Fault, FaultSchedule
from .scenarios import Scenario
from .sensors import SensorModel, load_sensor_model
from .vehicle import TireForceDisturbance, VehicleModel, VehicleState


class PlantSim:
    """The simulated plant for one scenario.

    :param scenario: the scenario (friction, speeds, steering, default faults, driver).
    :param params: vehicle parameters (None: config/vehicle.yaml); scenario.k0_override applied.
    :param tire: the plant's true tire (None: config/tire.yaml).
    :param sensors: sensor model (None: config/sensors.yaml default preset).
    :param rng_seed: seed of the sensor-noise generator.
    :param control_dt: control period, s (inputs held over it).
    :param integration_dt: integration step, s (control_dt must be a whole multiple).
    :param mu: true friction override (None: scenario.mu).
    :param faults: fault schedule override (None: scenario.faults; FaultSchedule() = healthy).
    :param driver_lag_s: driver response lag tau3 override (eq. 47).
    :param disturbance: tire-force disturbance override; 'scenario' uses the scenario's,
        None = none.
    :param tire_rear: the plant's true rear tire (None: ``tire`` on all wheels).
    :param sensor_faults: wheel-speed sensor faults (fourwia_plant.mismatch specs or
        SensorFault), applied to the readings after the noise.
    :raises ValueError: on inconsistent steps or a bad sensor fault.
    """

    def __init__(self, scenario: Scenario, params: VehicleParams | None = None,
                 tire: TireModel | None = None, sensors: SensorModel | None = None,
                 rng_seed: int = 0, control_dt: float = 0.005, integration_dt: float = 0.001,
                 mu: float | None = None, faults: FaultSchedule | None = None,
                 driver_lag_s: float | None = None, disturbance: Any = 'scenario',
                 tire_rear: TireModel | None = None, sensor_faults: Any = None) -> None:
        if not (control_dt > 0.0 and integration_dt > 0.0):
            raise ValueError('control_dt and integration_dt must be > 0')
        n_sub = control_dt / integration_dt
        if abs(n_sub - round(n_sub)) > 1e-6 or round(n_sub) < 1:
            raise ValueError(f'control_dt ({control_dt}) must be a whole multiple of '
                             'integration_dt '
                             f'({integration_dt})')
        self.scenario = scenario
        params = params if params is not None else load_vehicle_params()
        if scenario.k0_override is not None:
            params = with_overrides(params, k0=scenario.k0_override)
        self.params = params
        self.tire = tire if tire is not None else load_tire_model()
        self.tire_rear = tire_rear if tire_rear is not None else self.tire
        self.sensor_faults = SensorFaultInjector(parse_sensor_faults(sensor_faults), rng_seed)
        self.sensors = sensors if sensors is not None else load_sensor_model()
        self.rng_seed = int(rng_seed)
        self.control_dt = float(control_dt)
        self.integration_dt = float(integration_dt)
        self._n_sub = int(round(n_sub))
        self.mu = float(scenario.mu if mu is None else mu)
        self._faults_init = faults if faults is not None else scenario.faults
        if disturbance == 'scenario':
            cfg = scenario.tire_force_disturbance
            if cfg is not None:
                cfg = dict(cfg)
                if 'seed' in cfg:
                    cfg['seed'] = int(cfg['seed'])
                disturbance = TireForceDisturbance(**cfg)
            else:
                disturbance = None
        self.disturbance = disturbance
        self.vehicle = VehicleModel(self.params, self.tire, self.mu, disturbance,
                                    tire_rear=self.tire_rear)
        self.driver = CorrectiveDriver.from_config(scenario.driver, self.control_dt, driver_lag_s)
        self.reset()

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> SensorSample:
        """Restart the scenario at t = 0 (initial speed v0, free-rolling wheels, zero torque).

        :returns: the t = 0 sensor sample.
        """
        self.faults = FaultSchedule(list(self._faults_init.faults))
        self.rng = np.random.default_rng(self.rng_seed)
        self.sensor_faults.reset()
        self._k_step = 0
        state = VehicleState.rolling(self.scenario.v0_mps, self.params.r_eff_m)
        self._st = VehicleModel.pack(state)
        self.vehicle._last['fz'] = [float(v) for v in
                                    _static_loads(self.params)]  # truth before the first step
        self.driver.reset()
        self._u = np.zeros(4)
        self._update_steering()
        self._next_sample_t = 0.0
        self._sample = self._measure()
        return self._sample

    @property
    def t_s(self) -> float:
        """Current simulation time, s."""
        return self._st[0]

    @property
    def state(self) -> VehicleState:
        """Current true state (copy)."""
        return VehicleModel.unpack(self._st)

    def _fault_time(self) -> float | None:
        return self.faults.first_onset_s()

    def _update_steering(self) -> None:
        t = self._st[0]
        self._delta_scn = self.scenario.steering(t)
        self._delta_corr = self.driver.step(t, self._st[2], self._st[3], self._fault_time())
        self._delta = self._delta_scn + self._delta_corr

    def _measure(self) -> SensorSample:
        sample = self.sensors.sample(VehicleModel.unpack(self._st), self._delta, self.rng)
        if self.sensor_faults:
            sample = dataclasses.replace(
                sample, omega_radps=self.sensor_faults.apply(sample.t_s, sample.omega_radps))
        # what the motor drivers executed over the period just ended (the setpoint, k0 u
        # after their clamp; a faulty motor's true torque differs: that is what is diagnosed)
        p = self.params
        sample.applied_torque_nm = u_to_torque(clip_u(self._u, p.u_min, p.u_max), p.k0)
        return sample

    # ------------------------------------------------------------------ stepping
    def driver_reference(self, t: float | None = None) -> tuple:
        """Driver reference: desired speed and the road-wheel angle applied this period.

        :param t: time, s (None: now). For t other than now, the scenario steering at t plus the
            current driver correction.
        :returns: (desired_speed_mps, road_wheel_angle_rad).
        """
        if t is None or abs(t - self._st[0]) < 1e-9:
            return self.scenario.desired_speed(self._st[0]), self._delta
        return self.scenario.desired_speed(t), self.scenario.steering(t) + self._delta_corr

    def step(self, u) -> SensorSample:
        """Advance one control period with u held.

        :param u: control signals [4] (torque = k u; clamped to [u_min, u_max]).
        :returns: the sensor sample at the end of the period (held if the sensor rate is lower).
        :raises ValueError: on NaN/inf or wrong length.
        """
        ua = np.asarray(u, dtype=float)
        if ua.shape != (4,) or not np.all(np.isfinite(ua)):
            raise ValueError(f'u must be 4 finite numbers, got {u!r}')
        self._u = ua.copy()
        k0 = self.params.k0
        faults = self.faults

        def gains(t: float) -> list:
            mult = faults.multipliers(t)
            return [k0 * mult[0], k0 * mult[1], k0 * mult[2], k0 * mult[3]]

        self.vehicle.integrate(self._st, ua.tolist(), self._delta, gains, self.integration_dt,
                               self._n_sub)
        self._k_step += 1
        self._st[0] = self._k_step * self.control_dt  # no drift of the clock
        self._update_steering()
        t = self._st[0]
        if t + 1e-9 >= self._next_sample_t:
            self._sample = self._measure()
            self._next_sample_t = t + 1.0 / self.sensors.rate_hz - 1e-9
        return self._sample

    def inject_fault(self, fault: Fault) -> None:
        """Add a fault to the running schedule.

        :param fault: the fault (onset may be in the past: effective immediately).
        """
        self.faults.add(fault)

    def truth(self) -> Dict[str, Any]:
        """True quantities FOR LOGGING / SCORING ONLY (never feed them to estimator or controller).

        :returns: dict with t_s, k[4], mu, fx_n[4], fy_n[4], fz_n[4], slip_ratio[4],
            slip_angle_rad[4], froll_n[4], disturbance_n[4], delta_rad, u[4], state.
        """
        v = self.vehicle
        t = self._st[0]
        return {
            't_s': t,
            'k': self.faults.gains(t, self.params.k0),
            'mu': self.mu,
            'fx_n': v.last_fx_n,
            'fy_n': v.last_fy_n,
            'fz_n': v.last_fz_n,
            'slip_ratio': v.last_slip_ratio,
            'slip_angle_rad': v.last_slip_angle_rad,
            'froll_n': v.last_froll_n,
            'disturbance_n': v.last_disturbance_n,
            'delta_rad': self._delta,
            'delta_correction_rad': self._delta_corr,
            'u': self._u.copy(),
            'state': self.state,
        }


def _static_loads(p: VehicleParams):
    from fourwia_model.kinematics import static_normal_loads
    return static_normal_loads(p)


def run_open_loop(scenario: Scenario, params: VehicleParams | None = None,
                  tire: TireModel | None = None, sensors: SensorModel | None = None,
                  rng_seed: int = 0, duration_s: float | None = None,
                  faults: FaultSchedule | None = None, driver_lag_s: float | None = None,
                  mu: float | None = None, control_dt: float = 0.005,
                  integration_dt: float = 0.001,
                  u_fn: Callable[[PlantSim, SensorSample], np.ndarray] | None = None,
                  kp_n_per_mps: float = SPEED_KP_N_PER_MPS) -> Dict[str, np.ndarray]:
    """Run a scenario without the FTC: constant torque (diag-*) or equal-torque speed following.

    :param scenario: scenario.
    :param params: vehicle parameters (None: config).
    :param tire: tire (None: config).
    :param sensors: sensors (None: config default).
    :param rng_seed: sensor-noise seed.
    :param duration_s: run length (None: scenario.duration_s).
    :param faults: fault override (None: scenario faults).
    :param driver_lag_s: driver lag tau3 override.
    :param mu: friction override.
    :param control_dt: control period, s.
    :param integration_dt: integration step, s.
    :param u_fn: custom policy (sim, sample) -> u[4]; default as described above.
    :param kp_n_per_mps: speed-following gain.
    :returns: log dict of arrays: t_s, x_m, y_m, psi_rad, vx_mps, vy_mps, yaw_rate_radps,
        omega_radps (N,4), torque_nm (N,4), u (N,4), k (N,4), fx_n (N,4), fz_n (N,4), delta_rad,
        delta_correction_rad, v_des_mps, and meas_* sensor channels.
    """
    sim = PlantSim(scenario, params, tire, sensors, rng_seed, control_dt, integration_dt, mu,
                   faults, driver_lag_s)
    sample = sim.reset()
    dur = scenario.duration_s if duration_s is None else float(duration_s)
    n = int(round(dur / control_dt))
    p = sim.params
    keys = ('t_s', 'x_m', 'y_m', 'psi_rad', 'vx_mps', 'vy_mps', 'yaw_rate_radps', 'delta_rad',
            'delta_correction_rad', 'v_des_mps', 'meas_vx_mps', 'meas_yaw_rate_radps')
    log: Dict[str, list] = {k: [] for k in keys}
    for k in ('omega_radps', 'torque_nm', 'u', 'k', 'fx_n', 'fz_n', 'meas_omega_radps'):
        log[k] = []

    def record(u: np.ndarray) -> None:
        st = sim._st
        t = st[0]
        for key, val in zip(keys, (t, st[1], st[2], st[3], st[4], st[5], st[6], sim._delta,
                                   sim._delta_corr, scenario.desired_speed(t), sample.vx_mps,
                                   sample.yaw_rate_radps)):
            log[key].append(val)
        log['omega_radps'].append(st[7:11])
        log['torque_nm'].append(st[11:15])
        log['u'].append(list(u))
        log['k'].append(sim.faults.gains(t, p.k0))
        log['fx_n'].append(list(sim.vehicle._last['fx']))
        log['fz_n'].append(list(sim.vehicle._last['fz']))
        log['meas_omega_radps'].append(sample.omega_radps)

    for _ in range(n):
        if u_fn is not None:
            u = np.asarray(u_fn(sim, sample), dtype=float)
        elif scenario.constant_torque_nm is not None:
            u = np.full(4, scenario.constant_torque_nm / p.k0)
        else:
            t = sample.t_s
            v_des, _ = sim.driver_reference(t)
            u = speed_following_torques(v_des, sample.vx_mps, p, scenario.desired_accel(t),
                                        kp_n_per_mps)
        record(u)
        sample = sim.step(u)
    record(np.full(4, np.nan))
    return {k: np.array(v, dtype=float) for k, v in log.items()}
