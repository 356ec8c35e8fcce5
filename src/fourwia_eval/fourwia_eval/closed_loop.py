"""In-process closed loop: PlantSim + FaultDiagnoser + FaultTolerantController, and its scoring.

One control period (200 Hz):

    v_des, delta = sim.driver_reference()          # scenario + driver correction (eq. 47)
    out = controller.update(sample_k, v_des, delta, diag_{k-1})
    diag_k = diagnoser.update(sample_k, applied u of sample_k)   # what ran over (t_{k-1}, t_k]
    sample_{k+1} = sim.step(out.u)                 # plant, motors with faults, sensors

This is the node graph's lockstep order exactly: at each stamp the controller answers with the
diagnosis of the previous stamp (the diagnosis of this stamp is computed in parallel, in another
process), and the diagnosis takes u from what the sample says was applied over the period
before it (fourwia_diagnosis.pairing.applied_control: PlantSim reports it, zero before the
first command), as diagnosis_node does from the ``wheel_states`` effort. So the graph and this
loop give the same numbers. ``command_delay_periods`` makes the plant apply each command that
many periods late (a controller that answers late), as plant_node's parameter of that name. The
controller side runs the controller node's logic from the ftc core: the stamp pairing
(fourwia_ftc.pairing, lockstep), the fault memory (fourwia_ftc.fault_memory: a restarted or
forgetting diagnosis does not un-flag a wheel), and the safe command (fourwia_ftc.safe_command)
for a sample the core refuses.

The controller and the diagnoser see only samples, commands and nominal parameters. The scoring
below reads the plant's truth (true path, speeds, gains, friction), as scoring may.

Scoring definitions (the summary's ``tracking`` block):

* ``vx_rms_error_mps``: RMS over the run of true vx minus the scenario's desired speed.
* ``yaw_rate_rms_error_radps``: RMS of the true yaw rate minus a scoring copy of the reference
  model (same class and settings as the controller's, fed with the true vx, the driver's
  road-wheel angle and the true friction for the friction limit), so every controller is scored
  against the same reference.
* lateral error: distance of the true CG path from the reference path.
  - scenarios whose scenario steering is zero throughout (``straight-line``, ``diag-*``): the line
    y = 0;
  - manoeuvres (``j-turn``, ``lane-change``): the path of a fault-free run of the ``ftc``
    controller with the same scenario, friction, duration, sensor seed and driver input (no
    driver correction), cached per scenario. Distance = nearest-point distance to that
    polyline (cross-track, so a speed deficit alone is not counted as path error); the signed
    offset is positive to the left of the reference path's direction (ISO 8855).
  ``lateral_error_max_m`` (with ``lateral_error_final_m``, ``lateral_offset_final_m``) measures
  every controller against that one reference, the fault-free path of ``ftc``: it says how far
  a car ends from where the healthy fault-tolerant car goes, but it is not a fair score of the
  baselines, whose own healthy path differs (j-turn, open-loop fault-free 1.92 m from the ftc
  path; a fault that turns it the other way *reduces* this figure, fl x0.5: 0.227 m).
* ``lateral_error_max_own_m``: the same distance from the fault-free path of the *same*
  controller (same scenario, friction, duration, seed, no driver correction), so a fault is
  scored by what it does to that controller. For the y = 0 line (straight runs) and for a
  given or no reference path both keys are the same figure. The fault-free paths are cached per
  controller (``_REFERENCE_CACHE``, key with the controller first).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable

import numpy as np

from fourwia_diagnosis.config import load_diagnosis_config
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_diagnosis.pairing import applied_control
from fourwia_ftc.config import MODES, ControllerConfig, load_controller_config
from fourwia_ftc.controller import FaultTolerantController
from fourwia_ftc.fault_memory import FaultMemory
from fourwia_ftc.pairing import DiagnosisPairing
from fourwia_ftc.reference import ReferenceModel
from fourwia_ftc.safe_command import SafeCommand
from fourwia_model import WHEELS
from fourwia_model.actuators import SAFE_HOLD_S, SAFE_RAMP_NM_PER_S, SafeRamp, torque_to_u
from fourwia_model.params import load_vehicle_params, with_overrides
from fourwia_model.tire import load_tire_model
from fourwia_plant.mismatch import parse_plant_tire, parse_sensor_faults, plant_tires
from fourwia_plant.motors import FaultSchedule, parse_fault
from fourwia_plant.scenarios import Scenario, load_scenario
from fourwia_plant.sim import PlantSim

_REFERENCE_CACHE: dict[tuple, np.ndarray] = {}


def parse_faults(faults: Any) -> FaultSchedule | None:
    """Fault argument -> FaultSchedule (None = the scenario's default).

    :param faults: None; 'none' / [] / ['none'] (fault-free); a FaultSchedule; a string or list of
        strings 'WHEEL:FACTOR@SECONDS' (fourwia_plant.motors.parse_fault syntax)
    :raises ValueError: on a malformed fault
    """
    if faults is None:
        return None
    if isinstance(faults, FaultSchedule):
        return faults
    if isinstance(faults, str):
        faults = [faults]
    items = list(faults)
    if not items or [str(f).strip().lower() for f in items] == ['none']:
        return FaultSchedule()
    if any(str(f).strip().lower() == 'none' for f in items):
        raise ValueError("'none' cannot be combined with other faults")
    return FaultSchedule([f if not isinstance(f, str) else parse_fault(f) for f in items])


def scaled_speed(scn: Scenario, factor: float) -> Scenario:
    """The scenario with its initial speed and desired-speed profile times factor (> 0)."""
    if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0.0):
        raise ValueError(f'speed scale must be > 0, got {factor!r}')
    t, v = scn.speed_profile
    return dataclasses.replace(scn, v0_mps=scn.v0_mps * factor,
                               speed_profile=(tuple(t), tuple(x * factor for x in v)))


def _is_straight(scn: Scenario) -> bool:
    return scn.steering_sine is None and all(abs(d) < 1e-12 for d in scn.steering_profile[1])


def cross_track(path_xy: np.ndarray, ref_xy: np.ndarray) -> np.ndarray:
    """Signed distance of each point of path_xy from the polyline ref_xy (+ left of it), m.

    :param path_xy: (N, 2) points
    :param ref_xy: (M, 2) reference polyline, M >= 2 (consecutive duplicates are dropped)
    """
    keep = np.r_[True, np.any(np.diff(ref_xy, axis=0) != 0.0, axis=1)]
    ref = ref_xy[keep]
    if len(ref) < 2:
        raise ValueError('reference path needs at least two distinct points')
    a = ref[:-1]
    d = ref[1:] - a
    len2 = np.einsum('ij,ij->i', d, d)
    out = np.empty(len(path_xy))
    for k0 in range(0, len(path_xy), 256):
        q = path_xy[k0:k0 + 256]
        rel = q[:, None, :] - a[None, :, :]
        s = np.clip(np.einsum('nij,ij->ni', rel, d) / len2, 0.0, 1.0)
        diff = rel - s[..., None] * d[None, :, :]
        dist2 = np.einsum('nij,nij->ni', diff, diff)
        j = np.argmin(dist2, axis=1)
        n = np.arange(len(q))
        cross = d[j, 0] * rel[n, j, 1] - d[j, 1] * rel[n, j, 0]
        out[k0:k0 + 256] = np.sqrt(dist2[n, j]) * np.where(cross >= 0.0, 1.0, -1.0)
    return out


def _sensor_events(log: dict) -> list[dict]:
    """The summary's diagnosis.sensor_faults: per wheel the first sample its sensor was flagged."""
    flags = log.get('sensor_fault')
    if flags is None:
        return []
    kinds = log.get('sensor_fault_kind') or [''] * 4
    out = []
    for i, wheel in enumerate(WHEELS):
        rows = np.flatnonzero(flags[:, i])
        if len(rows):
            out.append({'wheel': wheel, 'kind': str(kinds[i]),
                        'time_s': float(log['t_s'][rows[0]])})
    return out


def _flag_events(t: np.ndarray, faulty: np.ndarray, k_true: np.ndarray, k_hat: np.ndarray,
                 k0: float) -> tuple[list, list]:
    detected, false_alarms = [], []
    for i, wheel in enumerate(WHEELS):
        f = faulty[:, i]
        rises = np.flatnonzero(f & ~np.r_[False, f[:-1]])
        got = False
        for n in rises:
            if k_true[n, i] < k0 * (1.0 - 1e-9):
                if not got:
                    detected.append({'wheel': wheel, 'time_s': float(t[n]),
                                     'k_hat': float(k_hat[n, i])})
                    got = True
            else:
                false_alarms.append({'wheel': wheel, 'time_s': float(t[n])})
    return detected, false_alarms


def run_scenario(scenario: Scenario | str, controller: str = 'ftc', faults: Any = None,
                 driver_lag_s: float | None = None, duration_s: float | None = None,
                 mu: float | None = None, *, rng_seed: int = 0, sensors: Any = None,
                 controller_config: ControllerConfig | None = None, diagnosis_config: Any = None,
                 params: Any = None, tire: Any = None, control_dt: float = 0.005,
                 reference_path: np.ndarray | None | str = 'auto',
                 progress: Callable[[float, float], None] | None = None,
                 plant_tire: str | None = None, sensor_faults: Any = None,
                 speed_scale: float | None = None,
                 command_delay_periods: int = 0) -> tuple[dict, dict]:
    """Run one scenario in-process and score it.

    :param scenario: Scenario or its name
    :param controller: 'ftc', 'no-reconfig' or 'open-loop' (ignored for constant-torque diag-*
        scenarios, whose torques are the scenario's)
    :param faults: None = scenario default; see parse_faults
    :param driver_lag_s: None = the driver does not correct; else eq. 47 with this lag tau3
        (the scenario must define the driver model)
    :param duration_s: None = scenario duration
    :param mu: true friction override (None = scenario)
    :param rng_seed: sensor-noise seed
    :param sensors: SensorModel (None = plant default)
    :param controller_config: ControllerConfig (None = config/controller.yaml)
    :param diagnosis_config: DiagnosisConfig (None = diagnosis default; known_mu scenarios get
        known_mu with the scenario's friction, as the paper's Fig. 3)
    :param params: nominal VehicleParams (None = config/vehicle.yaml, scenario k0_override)
    :param tire: nominal TireModel (None = config/tire.yaml)
    :param control_dt: control period, s
    :param reference_path: 'auto' (see module docstring), None (no lateral scoring against a
        path: y = 0 line), or an (M, 2) array of x, y
    :param progress: callback(t_s, duration_s) called about every simulated second
    :param plant_tire: the plant's true tire as scale factors on the nominal tire
        (fourwia_plant.mismatch: 'B=0.8', 'front.D=1.2,rear.B=0.9'); the diagnoser and the
        controller keep the nominal model. None: the plant's tire is the nominal one
    :param sensor_faults: wheel-speed sensor faults ('rr:bias:1.5@3', a list of them)
    :param speed_scale: None = the scenario's speeds; else its initial speed and desired-speed
        profile times this factor (> 0; the fault-free reference path is run at the same speed)
    :param command_delay_periods: the plant applies the command answering sample k over the
        period ending at k + 1 + this (0: on time; the command given before the first ones
        arrive is zero). A late controller; the diagnosis still sees what was applied
    :return: (log dict of numpy arrays, summary dict)
    :raises ValueError: on bad options
    """
    scn = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if speed_scale is not None:
        scn = scaled_speed(scn, speed_scale)
    if controller not in MODES:
        raise ValueError(f'controller must be one of {MODES}, got {controller!r}')
    schedule = parse_faults(faults)
    if driver_lag_s is not None:
        if not (math.isfinite(driver_lag_s) and driver_lag_s >= 0.0):
            raise ValueError(f'driver lag must be >= 0 s, got {driver_lag_s!r}')
        if not scn.driver:
            raise ValueError(f'scenario {scn.name} has no driver model (eq. 47); '
                             '--driver-lag applies to straight-line only')
        scn_run = dataclasses.replace(scn, driver={**scn.driver, 'enabled': True})
    else:
        scn_run = dataclasses.replace(scn, driver=None)
    duration = float(scn.duration_s if duration_s is None else duration_s)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f'duration must be > 0 s, got {duration_s!r}')
    if mu is not None and not (math.isfinite(mu) and 0.0 < mu <= 2.0):
        raise ValueError(f'mu must be in (0, 2], got {mu!r}')
    constant = scn.constant_torque_nm is not None
    nom = params if params is not None else load_vehicle_params()
    if scn.k0_override is not None and params is None:
        nom = with_overrides(nom, k0=scn.k0_override)
    tire_nom = tire if tire is not None else load_tire_model()
    cfg = controller_config if controller_config is not None else load_controller_config()
    front, rear = plant_tires(plant_tire, load_tire_model())   # the plant's own tire, scaled
    sensor_fault_list = parse_sensor_faults(sensor_faults)
    sim = PlantSim(scn_run, None, front, sensors, rng_seed, control_dt, mu=mu, faults=schedule,
                   driver_lag_s=driver_lag_s, tire_rear=rear, sensor_faults=sensor_fault_list)
    true_mu = sim.mu
    if diagnosis_config is None:
        diagnosis_config = load_diagnosis_config()
        if scn.known_mu:
            diagnosis_config = dataclasses.replace(diagnosis_config, known_mu=True,
                                                   mu_known=true_mu)
    diagnoser = FaultDiagnoser(nom, tire_nom, diagnosis_config, control_dt)
    ctrl = None if constant else FaultTolerantController(nom, tire_nom, cfg, control_dt,
                                                         mode=controller)
    scoring_ref = ReferenceModel(nom, tire_nom, cfg, control_dt)
    memory = FaultMemory()   # controller_node's defaults, as the graph runs them
    pairing = DiagnosisPairing(lockstep=True)
    if not (isinstance(command_delay_periods, int) and 0 <= command_delay_periods <= 100):
        raise ValueError(f'command_delay_periods must be an int in 0..100, got '
                         f'{command_delay_periods!r}')
    late = [np.zeros(4)] * command_delay_periods   # commands not yet at the plant, oldest first
    safe = SafeCommand(SafeRamp(SAFE_RAMP_NM_PER_S, SAFE_HOLD_S), nom.k0)

    n = int(round(duration / control_dt))
    n1 = n + 1
    log = {key: np.full(n1, np.nan) for key in (
        't_s', 'x_m', 'y_m', 'psi_rad', 'vx_mps', 'vy_mps', 'yaw_rate_radps', 'v_des_mps',
        'delta_rad', 'delta_correction_rad', 'vx_ref_mps', 'vy_ref_mps', 'yaw_rate_ref_radps',
        'yaw_rate_score_ref_radps', 'mu_used', 'iterations', 'solve_time_s', 'update_time_s',
        'residual', 'mu_bar', 'stiffness_factor')}
    for key in ('u', 'torque_nm', 'k_true', 'gains_used', 'mu_hat', 'k_hat', 'phi_nm', 'e_k',
                'e_k_threshold', 'omega_radps', 'slip', 'mu_sensitivity_nm',
                'decision_ratio'):
        log[key] = np.full((n1, 4), np.nan)
    for key in ('v', 'achieved'):
        log[key] = np.full((n1, 3), np.nan)
    log['faulty'] = np.zeros((n1, 4), dtype=bool)
    log['excited'] = np.zeros((n1, 4), dtype=bool)
    log['mu_observable'] = np.zeros((n1, 4), dtype=bool)
    log['sensor_fault'] = np.zeros((n1, 4), dtype=bool)
    log['fallback'] = np.zeros(n1, dtype=bool)
    fallback_reasons: dict[str, int] = {}

    k0 = nom.k0
    sample = sim.reset()
    diag_now = None       # diagnosis of this stamp
    u = np.zeros(4)
    next_progress = 1.0
    t_wall0 = time.perf_counter()
    for step in range(n1):
        st = sim.state
        t = st.t_s
        v_des, delta = sim.driver_reference()
        t_ns = int(round(t * 1e9))
        u_applied, why = applied_control(sample, k0, nom.u_min, nom.u_max)  # as the node
        if u_applied is None:
            raise RuntimeError(f'the plant sample at {t:.3f} s does not say what was applied '
                               f'({why})')
        diag_now = diagnoser.update(sample, u_applied)
        out = None
        if step < n:
            if constant:
                u = torque_to_u(np.full(4, scn.constant_torque_nm), k0)
            else:
                pairing.queue(t_ns, sample, (v_des, delta), 0.0)
                out = _control(ctrl, pairing, memory, safe, pairing.pop())
                u = out.u
        # the controller keeps this stamp's diagnosis for the next sample, fault memory applied
        pairing.add_diagnosis(t_ns, _remembered(memory, diag_now))
        sr, _, _ = scoring_ref.update(st.vx_mps, v_des, delta, true_mu)
        log['t_s'][step] = t
        log['x_m'][step] = st.x_m
        log['y_m'][step] = st.y_m
        log['psi_rad'][step] = st.psi_rad
        log['vx_mps'][step] = st.vx_mps
        log['vy_mps'][step] = st.vy_mps
        log['yaw_rate_radps'][step] = st.yaw_rate_radps
        log['omega_radps'][step] = st.omega_radps
        log['torque_nm'][step] = st.torque_nm
        log['v_des_mps'][step] = v_des
        log['delta_rad'][step] = delta
        log['delta_correction_rad'][step] = sim.driver.last_output_rad
        log['yaw_rate_score_ref_radps'][step] = sr[2]
        mult = sim.faults.multipliers(t)
        log['k_true'][step] = (k0 * mult[0], k0 * mult[1], k0 * mult[2], k0 * mult[3])
        log['mu_hat'][step] = diag_now.mu_hat
        log['k_hat'][step] = diag_now.k_hat
        log['phi_nm'][step] = diag_now.phi_nm
        log['e_k'][step] = diag_now.e_k
        log['e_k_threshold'][step] = diag_now.threshold
        log['faulty'][step] = diag_now.faulty
        log['excited'][step] = diag_now.excited
        if diag_now.decision_ratio is not None:
            log['decision_ratio'][step] = diag_now.decision_ratio
        log['mu_bar'][step] = diag_now.mu_bar
        log['stiffness_factor'][step] = diag_now.stiffness_factor
        if diag_now.mu_observable is not None:
            log['mu_observable'][step] = diag_now.mu_observable
        if diag_now.sensor_fault is not None:
            log['sensor_fault'][step] = diag_now.sensor_fault
        if diag_now.slip is not None:
            log['slip'][step] = diag_now.slip
        if diag_now.mu_sensitivity_nm is not None:
            log['mu_sensitivity_nm'][step] = diag_now.mu_sensitivity_nm
        if step == n:
            break
        log['u'][step] = u
        if out is not None:
            log['vx_ref_mps'][step], log['vy_ref_mps'][step], \
                log['yaw_rate_ref_radps'][step] = out.reference
            log['v'][step] = out.v
            log['achieved'][step] = out.achieved
            log['gains_used'][step] = out.gains_used
            log['mu_used'][step] = out.mu_used
            log['iterations'][step] = out.iterations
            log['solve_time_s'][step] = out.solve_time_s
            log['update_time_s'][step] = out.update_time_s
            log['residual'][step] = out.residual
            if out.fallback is not None:
                log['fallback'][step] = True
                key = out.fallback.split(':')[0]
                fallback_reasons[key] = fallback_reasons.get(key, 0) + 1
        if late:
            late.append(u)
            sample = sim.step(late.pop(0))
        else:
            sample = sim.step(u)
        if progress is not None and sim.t_s >= next_progress:
            progress(sim.t_s, duration)
            next_progress += 1.0
    wall = time.perf_counter() - t_wall0
    log['sensor_fault_kind'] = list(diag_now.sensor_fault_kind or [''] * 4)

    return log, summarize(
        log, scn, controller=controller, faults=sim.faults, mu=true_mu,
        driver_lag_s=driver_lag_s, duration_s=duration, wall_s=wall, rng_seed=rng_seed,
        control_dt=control_dt, sensors=sensors, controller_config=cfg, params=params, tire=tire,
        reference_path=reference_path, fallback_reasons=fallback_reasons,
        plant_tire=plant_tire, sensor_faults=sensor_fault_list)


def _remembered(memory: FaultMemory, diag):
    """The diagnosis as the controller keeps it (fault memory applied; events not logged)."""
    return memory.apply(diag)[0]


def _control(ctrl: FaultTolerantController, pairing: DiagnosisPairing, memory: FaultMemory,
             safe: SafeCommand, pending):
    """One controller cycle as controller_node runs it in lockstep (fault-memory re-probe,
    safe command for a refused sample, last good command remembered)."""
    sample = pending.sample
    v_des, delta = pending.reference
    if memory.take_reprobe():
        ctrl.reset()
    try:
        out = ctrl.update(sample, v_des, delta, pairing.diagnosis_for(pending))
        safe.leave()
    except ValueError as err:
        out = safe.output(ctrl, sample.t_s, sample.t_s, f'input refused: {err}')[0]
    safe.sent(sample.t_s, out.torque_cmd_nm, out.safe_mode)
    return out


def _offset(path: np.ndarray, ref_xy: np.ndarray) -> np.ndarray:
    """Signed cross-track offset of path from ref_xy, the reference extended straight ahead
    (so a run that got further than the reference is still measured), m."""
    tail = ref_xy[-1] + (ref_xy[-1] - ref_xy[-2]) / max(
        np.linalg.norm(ref_xy[-1] - ref_xy[-2]), 1e-9) * np.array([[50.0], [100.0]])
    return cross_track(path, np.vstack([ref_xy, tail]))


def _fault_free_path(controller: str, this_path: np.ndarray | None, *, scn: Scenario,
                     true_mu: float, duration: float, rng_seed: int, control_dt: float,
                     sensors: Any, cfg: ControllerConfig, params: Any, tire: Any,
                     plant_tire: str | None) -> np.ndarray:
    """The path of a fault-free run of ``controller`` (no driver correction, no sensor fault,
    the run's plant tire), cached.

    :param this_path: the path of the run being scored when it is that fault-free run itself
        (stored instead of running it again), else None
    """
    key = (controller, repr(scn), true_mu, duration, rng_seed, control_dt, id(sensors), cfg,
           id(params), id(tire), plant_tire)
    ref_xy = _REFERENCE_CACHE.get(key)
    if ref_xy is None and this_path is not None:
        ref_xy = this_path.copy()
    if ref_xy is None:
        ref_log, _ = run_scenario(scn, controller, 'none', None, duration, true_mu,
                                  rng_seed=rng_seed, sensors=sensors, controller_config=cfg,
                                  params=params, tire=tire, control_dt=control_dt,
                                  reference_path=None, plant_tire=plant_tire)
        ref_xy = np.column_stack([ref_log['x_m'], ref_log['y_m']])
    if key not in _REFERENCE_CACHE:
        if len(_REFERENCE_CACHE) >= 64:
            _REFERENCE_CACHE.clear()
        _REFERENCE_CACHE[key] = ref_xy
    return ref_xy


def summarize(log: dict, scenario: Scenario | str, *, controller: str = 'ftc', faults: Any = None,
              mu: float | None = None, driver_lag_s: float | None = None,
              duration_s: float | None = None, wall_s: float = math.nan, rng_seed: int = 0,
              control_dt: float = 0.005, sensors: Any = None,
              controller_config: ControllerConfig | None = None, params: Any = None,
              tire: Any = None, reference_path: np.ndarray | None | str = 'auto',
              fallback_reasons: dict | None = None, plant_tire: str | None = None,
              sensor_faults: Any = None) -> dict:
    """Score a run from its log: the summary of scripts/simulate.py and scripts/bringup.py.

    The log is run_scenario's (in-process) or the graph monitor's (fourwia_bringup): one row per
    sensor stamp with at least t_s, x_m, y_m, vx_mps, yaw_rate_radps, v_des_mps, delta_rad,
    k_true, and the diagnosis columns mu_hat, k_hat, phi_nm, e_k, faulty (rows of the stamp's
    diagnosis). Missing yaw_rate_score_ref_radps is computed here with the scoring reference
    model; controller performance figures are added when the log has update_time_s/iterations.

    :param faults: the run's fault schedule (FaultSchedule, fault strings, None = scenario's)
    :param mu: true friction (None = scenario's)
    :param wall_s: wall time of the run, s (for performance.realtime_factor)
    :param plant_tire: the run's plant-tire factors (the reference path is run with them)
    :param sensor_faults: the run's wheel-speed sensor faults (recorded in the summary)
    :return: the summary dict (keys in the module docstring and the fourwia_ftc README)
    """
    scn = load_scenario(scenario) if isinstance(scenario, str) else scenario
    schedule = parse_faults(faults)
    if schedule is None:
        schedule = scn.faults
    true_mu = float(scn.mu if mu is None else mu)
    duration = float(scn.duration_s if duration_s is None else duration_s)
    constant = scn.constant_torque_nm is not None
    nom = params if params is not None else load_vehicle_params()
    if scn.k0_override is not None and params is None:
        nom = with_overrides(nom, k0=scn.k0_override)
    k0 = nom.k0
    tire_nom = tire if tire is not None else load_tire_model()
    cfg = controller_config if controller_config is not None else load_controller_config()
    fallback_reasons = dict(fallback_reasons or {})
    wall = float(wall_s)
    n = len(log['t_s']) - 1
    if 'yaw_rate_score_ref_radps' not in log:
        scoring_ref = ReferenceModel(nom, tire_nom, cfg, control_dt)
        col = np.empty(n + 1)
        for k in range(n + 1):
            sr, _, _ = scoring_ref.update(float(log['vx_mps'][k]), float(log['v_des_mps'][k]),
                                          float(log['delta_rad'][k]), true_mu)
            col[k] = sr[2]
        log['yaw_rate_score_ref_radps'] = col
    # ------------------------------------------------------------------ scoring
    path = np.column_stack([log['x_m'], log['y_m']])
    straight = _is_straight(scn)
    ref_kwargs = dict(scn=scn, true_mu=true_mu, duration=duration, rng_seed=rng_seed,
                      control_dt=control_dt, sensors=sensors, cfg=cfg, params=params, tire=tire,
                      plant_tire=plant_tire)
    this_run_fault_free = (not constant and driver_lag_s is None and not schedule.faults
                           and not sensor_faults)
    own_offset = None
    if isinstance(reference_path, str) and reference_path == 'auto':
        if straight:
            ref_desc = 'line y = 0'
            ref_xy = None
        else:
            ref_xy = _fault_free_path('ftc', path if this_run_fault_free and controller == 'ftc'
                                      else None, **ref_kwargs)
            ref_desc = 'fault-free ftc run, same scenario, friction and driver input'
            if controller != 'ftc' and not constant:
                own_xy = _fault_free_path(controller, path if this_run_fault_free else None,
                                          **ref_kwargs)
                own_offset = _offset(path, own_xy)
    elif reference_path is None:
        ref_desc = 'line y = 0'
        ref_xy = None
    else:
        ref_xy = np.asarray(reference_path, dtype=float)
        ref_desc = 'given path'
    offset = log['y_m'].copy() if ref_xy is None else _offset(path, ref_xy)
    if own_offset is None:
        own_offset = offset
    lat = np.abs(offset)
    log['lateral_offset_m'] = offset

    vx_err = log['vx_mps'] - log['v_des_mps']
    r_err = log['yaw_rate_radps'] - log['yaw_rate_score_ref_radps']
    detected, false_alarms = _flag_events(log['t_s'], log['faulty'], log['k_true'],
                                          log['k_hat'], k0)
    used = slice(0, n)
    summary = {
        'scenario': scn.name,
        'controller': 'constant-torque' if constant else controller,
        'mu': true_mu,
        'duration_s': duration,
        'driver_lag_s': driver_lag_s,
        'faults': [{'wheel': WHEELS[f.wheel] if isinstance(f.wheel, int) else str(f.wheel),
                    'factor': float(f.factor), 'onset_s': float(f.onset_s)}
                   for f in schedule.faults],
        'plant_tire': parse_plant_tire(plant_tire),   # per axle: factors on B, C, D, E
        'sensor_faults_injected': [f.spec for f in parse_sensor_faults(sensor_faults)],
        'diagnosis': {
            'detected': detected,
            'false_alarms': false_alarms,
            'sensor_faults': _sensor_events(log),
            'final': {
                'mu_hat': [float(x) for x in log['mu_hat'][-1]],
                'k_hat': [float(x) for x in log['k_hat'][-1]],
                'phi': [float(x) for x in log['phi_nm'][-1]],
                'e_k': [float(x) for x in log['e_k'][-1]],
                'faulty': [bool(x) for x in log['faulty'][-1]],
                'mu_observable': ([bool(x) for x in log['mu_observable'][-1]]
                                  if 'mu_observable' in log else None),
                'stiffness_factor': (float(log['stiffness_factor'][-1])
                                     if 'stiffness_factor' in log else None),
            },
        },
        'tracking': {
            'vx_rms_error_mps': float(np.sqrt(np.mean(vx_err ** 2))),
            'yaw_rate_rms_error_radps': float(np.sqrt(np.mean(r_err ** 2))),
            'lateral_error_max_m': float(np.max(lat)),
            'lateral_error_max_own_m': float(np.max(np.abs(own_offset))),
            'lateral_error_final_m': float(lat[-1]),
            'lateral_offset_final_m': float(offset[-1]),
            'reference_path': ref_desc,
            'reference_path_own': (ref_desc if own_offset is offset else
                                   f'fault-free {controller} run, same scenario, friction and '
                                   'driver input'),
        },
        'performance': {
            'realtime_factor': duration / wall if wall > 0 else math.nan,
            'wall_time_s': wall,
            'control_dt_s': control_dt,
        },
    }
    if not constant and 'iterations' in log:
        iters = np.asarray(log['iterations'][used], dtype=float)
        solve = np.asarray(log['solve_time_s'][used], dtype=float)
        perf = summary['performance']
        if 'update_time_s' in log:
            upd = np.asarray(log['update_time_s'][used], dtype=float)
            ok = np.isfinite(upd)
            if ok.any():
                perf['controller_update_us_mean'] = float(np.mean(upd[ok]) * 1e6)
                perf['controller_update_us_p99'] = float(np.percentile(upd[ok], 99) * 1e6)
        ok = np.isfinite(iters)
        if ok.any():
            perf['allocation_iterations_mean'] = float(np.mean(iters[ok]))
            perf['allocation_iterations_max'] = int(np.max(iters[ok]))
            perf['allocation_solve_us_mean'] = float(np.mean(solve[np.isfinite(solve)]) * 1e6)
        perf['fallbacks'] = int(np.sum(log['fallback']))
        perf['fallback_reasons'] = fallback_reasons
    return summary
