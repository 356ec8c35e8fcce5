"""In-process diagnosis runs on the plant core: reproductions (paper Figs. 3-5) and the two grids.

A tiny loop shared by the tests and ``scripts/plot_diagnosis.py``: ``PlantSim`` (truth) with
constant torques, the sensor model, and a ``FaultDiagnoser`` that sees only the samples, the
command u and nominal parameters. The *scoring* here reads the plant's truth (true gains, the
fault schedule); the diagnoser never does.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import time
from typing import Any, Sequence

import numpy as np

from fourwia_diagnosis.config import DiagnosisConfig, load_diagnosis_config
from fourwia_diagnosis.estimator import FaultDiagnoser
from fourwia_model import WHEELS
from fourwia_model.params import load_vehicle_params
from fourwia_model.tire import load_tire_model
from fourwia_plant.motors import Fault, FaultSchedule
from fourwia_plant.scenarios import load_scenario
from fourwia_plant.sensors import SensorModel, load_sensor_model
from fourwia_plant.sim import PlantSim

KMH = 1.0 / 3.6


@dataclass
class DiagnosisRun:
    """Logged arrays of one run (N samples; per-wheel arrays are (N, 4))."""

    scenario: str
    mu: float
    v0_mps: float
    torque_nm: float
    fault_wheel: int
    fault_factor: float
    fault_onset_s: float
    t_s: np.ndarray
    mu_hat: np.ndarray
    k_hat: np.ndarray
    phi_nm: np.ndarray
    e_k: np.ndarray
    threshold: np.ndarray
    detectability: np.ndarray
    faulty: np.ndarray
    excited: np.ndarray
    exceeding: np.ndarray
    decision_ratio: np.ndarray
    k_true: np.ndarray
    vx_mps: np.ndarray
    isolated_wheel: int
    detection_time_s: float
    first_alarm_s: float                 # first time any wheel was flagged (nan if never)
    us_per_update: float
    extra: dict = field(default_factory=dict)

    def window(self, t0: float, t1: float) -> np.ndarray:
        """Boolean mask of samples with t0 <= t < t1."""
        return (self.t_s >= t0) & (self.t_s < t1)

    def value_at(self, name: str, t: float) -> np.ndarray:
        """Per-wheel value of a logged field at the first sample at or after t."""
        i = min(int(np.searchsorted(self.t_s, t)), len(self.t_s) - 1)
        return getattr(self, name)[i]


def run_diagnosis(scenario: Any = 'diag-known-mu', *, mu: float | None = None,
                  v0_mps: float | None = None, torque_nm: float | None = None,
                  fault: tuple[int, float, float] | None | str = 'scenario',
                  duration_s: float | None = None, sensors: Any = 'perfect', seed: int = 0,
                  config: DiagnosisConfig | None = None, known_mu: bool | None = None,
                  mu0: float | None = None, phi0: float | None = None,
                  integration_dt_s: float = 0.001, control_dt_s: float = 0.005) -> DiagnosisRun:
    """Run one constant-torque scenario with the diagnoser in the loop.

    :param scenario: scenario name or ``Scenario``.
    :param mu: true friction override.
    :param v0_mps: initial speed override (m/s).
    :param torque_nm: constant torque command per wheel override (N m); u = torque / k0.
    :param fault: 'scenario' (its default), None (healthy) or (wheel index, factor, onset s).
    :param duration_s: run length override (s).
    :param sensors: 'perfect', 'default' or a SensorModel.
    :param seed: sensor-noise seed.
    :param config: diagnoser config (default: config/diagnosis.yaml).
    :param known_mu: override of the scenario's known_mu (the diagnoser is then told mu).
    :param mu0: initial mu_hat (None: config default, or the scenario mu when known_mu).
    :param phi0: initial phi (N m).
    :param integration_dt_s: plant integration step (s).
    :param control_dt_s: control / sample period (s).
    """
    scn = load_scenario(scenario) if isinstance(scenario, str) else scenario
    changes: dict[str, Any] = {}
    if v0_mps is not None:
        changes['v0_mps'] = float(v0_mps)
    if torque_nm is not None:
        changes['constant_torque_nm'] = float(torque_nm)
    if duration_s is not None:
        changes['duration_s'] = float(duration_s)
    if mu is not None:
        changes['mu'] = float(mu)
    if changes:
        scn = replace(scn, **changes)
    if scn.constant_torque_nm is None:
        raise ValueError(f'scenario {scn.name} has no constant torque; give torque_nm')
    if fault == 'scenario':
        faults = scn.faults
    elif fault is None:
        faults = FaultSchedule()
    else:
        wheel, factor, onset = fault
        faults = FaultSchedule([Fault(int(wheel), float(factor), float(onset))])
    if isinstance(sensors, str):
        sensor_model = (SensorModel.perfect() if sensors == 'perfect'
                        else load_sensor_model(preset=sensors))
    else:
        sensor_model = sensors
    sim = PlantSim(scn, sensors=sensor_model, rng_seed=seed, control_dt=control_dt_s,
                         integration_dt=integration_dt_s, faults=faults)
    params = sim.params                    # nominal = the plant's table values (k0 override too)
    tire = load_tire_model()          # nominal tire model, loaded independently
    cfg = config if config is not None else load_diagnosis_config()
    use_known = scn.known_mu if known_mu is None else bool(known_mu)
    if use_known != cfg.known_mu:
        cfg = cfg.replace(known_mu=use_known)
    diag = FaultDiagnoser(params, tire, cfg, control_dt_s)
    if use_known:
        diag.reset(mu0=scn.mu if mu0 is None else mu0, phi0=phi0)
    else:
        diag.reset(mu0=mu0, phi0=phi0)
    u = np.full(4, scn.constant_torque_nm / params.k0)
    n = int(round(scn.duration_s / control_dt_s))
    rows: dict[str, list] = {k: [] for k in ('t_s', 'mu_hat', 'k_hat', 'phi_nm', 'e_k',
                                             'threshold', 'detectability', 'faulty', 'excited',
                                             'exceeding', 'decision_ratio', 'k_true',
                                             'vx_mps')}
    sim.reset()
    spent = 0.0
    first_alarm = math.nan
    out = None
    for _ in range(n):
        sample = sim.step(u)
        t0 = time.perf_counter()
        out = diag.update(sample, u)
        spent += time.perf_counter() - t0
        if math.isnan(first_alarm) and out.faulty.any():
            first_alarm = out.t_s
        rows['t_s'].append(out.t_s)
        for key in ('mu_hat', 'k_hat', 'phi_nm', 'e_k', 'threshold', 'detectability', 'faulty',
                    'excited', 'exceeding', 'decision_ratio'):
            rows[key].append(getattr(out, key))
        rows['k_true'].append(sim.faults.gains(out.t_s, params.k0))   # scoring only
        rows['vx_mps'].append(sim.state.vx_mps)                        # scoring only
    arr = {k: np.array(v) for k, v in rows.items()}
    f = faults.faults[0] if faults.faults else None
    return DiagnosisRun(
        scenario=scn.name, mu=scn.mu, v0_mps=scn.v0_mps, torque_nm=scn.constant_torque_nm,
        fault_wheel=int(f.wheel) if f is not None else -1,
        fault_factor=f.factor if f is not None else 1.0,
        fault_onset_s=f.onset_s if f is not None else math.nan,
        isolated_wheel=out.isolated_wheel if out is not None else -1,
        detection_time_s=out.detection_time_s if out is not None else math.nan,
        first_alarm_s=first_alarm, us_per_update=1e6 * spent / max(n, 1), **arr)


# ---------------------------------------------------------------------------- grids
def torque_for_utilisation(params: Any, mu: float, utilisation: float,
                           torque_cap_nm: float | None = None) -> float:
    """Equal per-wheel torque that uses a given share of the front tires' friction.

    With four equal torques T the car accelerates at about 4 T / (R m), unloading each front
    wheel by m ax h / (2 L); solving T / R = eta mu (Fz0 - m ax h / (2 L)) for T gives
    T = R eta mu Fz0 / (1 + 2 eta mu h / L). Capped at ``torque_cap_nm`` (default: 95 % of
    k0 u_max).

    :param params: vehicle parameters.
    :param mu: friction (-).
    :param utilisation: eta, share of the front tires' friction (-).
    :param torque_cap_nm: upper cap (N m).
    """
    big_l = params.l_f_m + params.l_r_m
    fz0 = 0.5 * params.mass_kg * params.g_mps2 * params.l_r_m / big_l
    torque = params.r_eff_m * utilisation * mu * fz0 / (
        1.0 + 2.0 * utilisation * mu * params.h_cg_m / big_l)
    cap = 0.95 * params.k0 * params.u_max if torque_cap_nm is None else torque_cap_nm
    return float(min(torque, cap))


def utilisation_for_torque(params: Any, mu: float, torque_nm: float) -> float:
    """Inverse of :func:`torque_for_utilisation`: front-tire friction share used (-)."""
    big_l = params.l_f_m + params.l_r_m
    fz0 = 0.5 * params.mass_kg * params.g_mps2 * params.l_r_m / big_l
    return float(torque_nm / (params.r_eff_m * mu * fz0
                              - 2.0 * torque_nm * mu * params.h_cg_m / big_l))


TORQUE_LEVELS = {'light': 0.1, 'medium': 0.4, 'high': 0.8}
"""Grid torque levels as front-tire friction utilisation (0.8 = near the friction limit)."""


def no_false_alarm_grid(mus: Sequence[float] = (0.3, 0.5, 0.8, 1.0),
                        speeds_kmh: Sequence[float] = (15.0, 50.0, 100.0),
                        levels: Sequence[str] = ('light', 'medium', 'high'),
                        duration_s: float = 4.0, sensors: Any = 'default', seed: int = 11,
                        config: DiagnosisConfig | None = None) -> list[dict]:
    """Healthy constant-torque runs over friction x speed x torque: any flag is a false alarm.

    :return: one row per run: mu, v_kmh, level, torque_nm, false_alarm (bool), alarm_wheel,
        max_ratio (max decision residual / eq. 36 bound over excited samples), max_raw_ratio
        (the same for the plain |e_k| / threshold, without common-slip rejection),
        excited_share.
    """
    params = load_vehicle_params()
    rows = []
    for mu in mus:
        for v in speeds_kmh:
            for level in levels:
                torque = torque_for_utilisation(params, mu, TORQUE_LEVELS[level])
                run = run_diagnosis('diag-unknown-mu', mu=mu, v0_mps=v * KMH, torque_nm=torque,
                                    fault=None, duration_s=duration_s, sensors=sensors,
                                    seed=seed, config=config)
                exc = run.excited
                ratio = np.where(exc, run.decision_ratio, 0.0)
                raw = np.where(exc, np.abs(run.e_k) / run.threshold, 0.0)
                rows.append(dict(
                    mu=mu, v_kmh=v, level=level, torque_nm=torque,
                    utilisation=utilisation_for_torque(params, mu, torque),
                    false_alarm=bool(run.faulty.any()), alarm_wheel=run.isolated_wheel,
                    max_ratio=float(ratio.max()), max_raw_ratio=float(raw.max()),
                    excited_share=float(exc.mean()),
                    us_per_update=run.us_per_update))
                seed += 1
    return rows


def detection_grid(factors: Sequence[float] = (0.8, 0.6, 0.3, 0.0),
                   wheels: Sequence[int] = (0, 1, 2, 3),
                   cases: Sequence[tuple[float, float, float]] = ((0.8, 40.0, 90.0),
                                                                  (0.5, 70.0, 150.0)),
                   onset_s: float = 2.5, duration_s: float = 4.5, sensors: Any = 'default',
                   seed: int = 101, config: DiagnosisConfig | None = None) -> list[dict]:
    """Faults on each wheel x factor (x operating case); scored against eq. 39.

    :param cases: (mu, speed km/h, torque N m) operating points.
    :return: one row per run: mu, v_kmh, torque_nm, wheel, factor, fault_size |1 - factor|,
        bound_eq39 (4 R d0 / T0), guaranteed (fault_size > bound), detected, isolated_ok,
        delay_s (nan if not detected), early_alarm (flag before the onset).
    """
    cfg = config if config is not None else load_diagnosis_config()
    params = load_vehicle_params()
    rows = []
    for mu, v, torque in cases:
        bound = 4.0 * params.r_eff_m * cfg.d0_n / torque          # eq. 39
        for wheel in wheels:
            for factor in factors:
                run = run_diagnosis('diag-unknown-mu', mu=mu, v0_mps=v * KMH, torque_nm=torque,
                                    fault=(wheel, factor, onset_s), duration_s=duration_s,
                                    sensors=sensors, seed=seed, config=cfg)
                seed += 1
                early = (not math.isnan(run.first_alarm_s)) and run.first_alarm_s < onset_s
                detected = (not early) and run.isolated_wheel >= 0
                rows.append(dict(
                    mu=mu, v_kmh=v, torque_nm=torque, wheel=wheel, factor=factor,
                    fault_size=abs(1.0 - factor), bound_eq39=bound,
                    guaranteed=abs(1.0 - factor) > bound, detected=detected,
                    isolated_ok=detected and run.isolated_wheel == wheel,
                    delay_s=(run.detection_time_s - onset_s) if detected else math.nan,
                    early_alarm=early, k_hat_end=float(run.k_hat[-1, wheel]),
                    k_true_end=float(run.k_true[-1, wheel])))
    return rows


def no_false_alarm_markdown(rows: list[dict]) -> str:
    """Markdown table of the no-false-alarm grid."""
    lines = ['| mu | speed km/h | torque level | torque Nm | front utilisation | false alarm '
             '| max residual/bound | max abs(e_k)/threshold (no rejection) | excited share |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        alarm = f"YES ({WHEELS[r['alarm_wheel']]})" if r['false_alarm'] else 'no'
        lines.append(f"| {r['mu']:.1f} | {r['v_kmh']:.0f} | {r['level']} | {r['torque_nm']:.0f} "
                     f"| {r['utilisation']:.2f} | {alarm}"
                     f" | {r['max_ratio']:.2f} | {r['max_raw_ratio']:.2f} "
                     f"| {r['excited_share']:.2f} |")
    n_fa = sum(r['false_alarm'] for r in rows)
    lines.append('')
    lines.append(f'{len(rows)} healthy runs, {n_fa} false alarms.')
    return '\n'.join(lines)


def detection_markdown(rows: list[dict]) -> str:
    """Markdown table of the detection grid, grouped by operating case and factor."""
    lines = ['| mu | speed km/h | torque Nm | factor | abs(dk)/k0 | eq. 39 bound 4 R d0/T0 '
             '| guaranteed | detected | isolated | delay s (per wheel fl fr rl rr) |',
             '|---|---|---|---|---|---|---|---|---|---|']
    keys = []
    for r in rows:
        key = (r['mu'], r['v_kmh'], r['torque_nm'], r['factor'])
        if key not in keys:
            keys.append(key)
    for key in keys:
        group = [r for r in rows if (r['mu'], r['v_kmh'], r['torque_nm'], r['factor']) == key]
        det = sum(r['detected'] for r in group)
        iso = sum(r['isolated_ok'] for r in group)
        delays = ' '.join('-' if math.isnan(r['delay_s']) else f"{r['delay_s']:.2f}"
                          for r in group)
        g = group[0]
        lines.append(f"| {g['mu']:.1f} | {g['v_kmh']:.0f} | {g['torque_nm']:.0f} | "
                     f"{g['factor']:.1f} | {g['fault_size']:.1f} | {g['bound_eq39']:.2f} | "
                     f"{'yes' if g['guaranteed'] else 'no'} | {det}/{len(group)} | "
                     f"{iso}/{len(group)} | {delays} |")
    n = len(rows)
    det = sum(r['detected'] for r in rows)
    iso = sum(r['isolated_ok'] for r in rows)
    guar = [r for r in rows if r['guaranteed']]
    early = sum(r['early_alarm'] for r in rows)
    lines.append('')
    lines.append(f'{n} faulty runs: detected {det}/{n}, correctly isolated {iso}/{n}; '
                 f'of the {len(guar)} faults above the eq. 39 bound, detected '
                 f"{sum(r['detected'] for r in guar)}/{len(guar)}; alarms before the onset: "
                 f'{early}.')
    return '\n'.join(lines)
