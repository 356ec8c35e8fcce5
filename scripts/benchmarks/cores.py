"""Part cores: each core alone, per update (what bench_plant/diagnosis/controller.py measured).

* plant: PlantSim (vehicle + motors + faults + sensors + driver) on j-turn with the equal-torque
  speed-following driver (fourwia_model.actuators.speed_following_torques), x real time, best
  of 3; and the bare vehicle integrator (VehicleModel.integrate, 1 ms steps);
* diagnosis: FaultDiagnoser.update (four wheels) on pre-recorded noisy samples of
  diag-unknown-mu (default sensor noise, seed 3), so only the update is timed: median per
  update over repeats, and single-call p50 / p99;
* controller: the controller inputs of one closed-loop j-turn (benchmarks.loop) replayed into
  fresh controllers: allocation solver set up once and warm-started (onboard), set up per call
  (cold), and the open-loop mode (no solver): us per update and per allocation, iterations,
  fallbacks, CPU per update (best of `repeat` replays).
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from . import inprocess, loop
from .common import SCENARIO, dig, pct, say, stats_us

PLANT_DURATION_S = 10.0
INTEGRATION_DT_S = 0.001
CONTROL_DT_S = 0.005


def plantsim_realtime_factor(scenario: str, duration_s: float, repeats: int = 3) -> float:
    """x real time of the PlantSim loop under the speed-following driver (best of repeats)."""
    from fourwia_model.actuators import speed_following_torques
    from fourwia_plant.scenarios import load_scenario
    from fourwia_plant.sim import PlantSim

    sc = load_scenario(scenario)
    best = 0.0
    for _ in range(repeats):
        sim = PlantSim(sc, control_dt=CONTROL_DT_S, integration_dt=INTEGRATION_DT_S)
        sample = sim.reset()
        p = sim.params
        n = int(round(duration_s / CONTROL_DT_S))
        t0 = time.perf_counter()
        for _ in range(n):
            v_des, _delta = sim.driver_reference(sample.t_s)
            u = speed_following_torques(v_des, sample.vx_mps, p, sc.desired_accel(sample.t_s))
            sample = sim.step(u)
        best = max(best, duration_s / (time.perf_counter() - t0))
    return best


def vehicle_realtime_factor(duration_s: float, repeats: int = 3) -> float:
    """x real time of the bare vehicle integrator at 10 m/s, constant input (best of repeats)."""
    from fourwia_model.params import load_vehicle_params
    from fourwia_model.tire import load_tire_model
    from fourwia_plant.vehicle import VehicleModel, VehicleState

    params = load_vehicle_params()
    vm = VehicleModel(params, load_tire_model(), 0.8)
    n = int(round(duration_s / INTEGRATION_DT_S))
    gains = [30.0] * 4
    best = 0.0
    for _ in range(repeats):
        st = VehicleModel.pack(VehicleState.rolling(10.0, params.r_eff_m))
        t0 = time.perf_counter()
        vm.integrate(st, [2.0] * 4, 0.03, lambda _t: gains, INTEGRATION_DT_S, n)
        best = max(best, duration_s / (time.perf_counter() - t0))
    return best


def diagnosis_per_update(samples: int, repeats: int) -> dict[str, Any]:
    """FaultDiagnoser.update on recorded noisy samples: us per update."""
    import numpy as np

    from fourwia_diagnosis.config import load_diagnosis_config
    from fourwia_diagnosis.estimator import FaultDiagnoser
    from fourwia_model.tire import load_tire_model
    from fourwia_plant.scenarios import load_scenario
    from fourwia_plant.sensors import load_sensor_model
    from fourwia_plant.sim import PlantSim

    sim = PlantSim(load_scenario('diag-unknown-mu'), sensors=load_sensor_model(preset='default'),
                   rng_seed=3)
    sim.reset()
    u = np.full(4, 90.0 / sim.params.k0)
    recorded = [sim.step(u) for _ in range(samples)]
    cfg, tire = load_diagnosis_config(), load_tire_model()
    per_update = []
    for _ in range(repeats):
        diag = FaultDiagnoser(sim.params, tire, cfg, sim.control_dt)
        t0 = time.perf_counter()
        for smp in recorded:
            diag.update(smp, u)
        per_update.append(1e6 * (time.perf_counter() - t0) / len(recorded))
    single = []
    diag = FaultDiagnoser(sim.params, tire, cfg, sim.control_dt)
    for smp in recorded:
        t0 = time.perf_counter()
        diag.update(smp, u)
        single.append(time.perf_counter() - t0)
    st = stats_us(single)
    return {'samples': samples, 'repeats': repeats,
            'us_per_update_median': statistics.median(per_update),
            'us_per_update_best': min(per_update), 'single_call_us': st}


def controller_replay(rec: loop.LoopRecord, setup_once: bool, mode: str) -> dict[str, Any]:
    """Feed recorded controller inputs to a fresh controller; time each update."""
    from fourwia_ftc.controller import FaultTolerantController

    ctrl = FaultTolerantController(rec.params, rec.tire, rec.config, rec.control_dt_s,
                                   mode=mode, setup_once=setup_once)
    upd, alloc, iters, fallbacks = [], [], [], 0
    cpu0 = time.process_time()
    for sample, v_des, delta, diag in rec.inputs:
        t0 = time.perf_counter()
        out = ctrl.update(sample, v_des, delta, diag)
        upd.append(time.perf_counter() - t0)
        alloc.append(out.solve_time_s)
        iters.append(out.iterations)
        fallbacks += out.fallback is not None
    return {'update_s': upd, 'alloc_s': alloc, 'iterations': iters, 'fallbacks': fallbacks,
            'cpu_s': (time.process_time() - cpu0) / len(rec.inputs)}


def run(quick: bool, results: dict[str, Any]) -> dict[str, Any]:
    dur_plant = 5.0 if quick else PLANT_DURATION_S
    say(f'cores: plant ({SCENARIO} {dur_plant:g} s, speed-following driver), vehicle integrator')
    out: dict[str, Any] = {
        'plant': {'scenario': SCENARIO, 'duration_s': dur_plant,
                  'integration_dt_s': INTEGRATION_DT_S, 'control_dt_s': CONTROL_DT_S,
                  'plantsim_realtime_factor': plantsim_realtime_factor(SCENARIO, dur_plant),
                  'vehicle_integrator_realtime_factor': vehicle_realtime_factor(dur_plant)}}
    say('cores: FaultDiagnoser.update on recorded diag-unknown-mu samples')
    out['diagnosis'] = diagnosis_per_update(600 if quick else 1200, 3 if quick else 5)
    rec = loop.recorded(inprocess.duration(quick))
    repeat = 1 if quick else 3
    say(f'cores: controller, {len(rec.inputs)} recorded cycles replayed x {repeat} per variant')
    ctrl: dict[str, Any] = {}
    for label, once, mode in (('setup-once', True, 'ftc'), ('per-call', False, 'ftc'),
                              ('open-loop', True, 'open-loop')):
        best = None
        for _ in range(repeat):
            r = controller_replay(rec, once, mode)
            if best is None or sum(r['update_s']) < sum(best['update_s']):
                best = r
        ctrl[label] = {'update_us': stats_us(best['update_s']),
                       'allocation_us': stats_us(best['alloc_s']),
                       'iterations_mean': statistics.fmean(best['iterations']),
                       'iterations_max': max(best['iterations']),
                       'iterations_p99': pct(best['iterations'], 99),
                       'fallbacks': best['fallbacks'], 'cycles': len(best['update_s']),
                       'cpu_us_per_update': best['cpu_s'] * 1e6}
    out['controller'] = ctrl
    out['controller_setup_once_speedup'] = (ctrl['per-call']['update_us']['mean']
                                            / ctrl['setup-once']['update_us']['mean'])
    pl = out['plant']
    say(f'   PlantSim {pl["plantsim_realtime_factor"]:.1f}x, integrator '
        f'{pl["vehicle_integrator_realtime_factor"]:.1f}x; diagnosis '
        f'{out["diagnosis"]["us_per_update_median"]:.1f} us/update; set-up once '
        f'{out["controller_setup_once_speedup"]:.1f}x faster than per call')
    return out


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    return {'plantsim_realtime_factor': dig(fig, 'plant', 'plantsim_realtime_factor'),
            'diagnosis_core_us_per_update': dig(fig, 'diagnosis', 'us_per_update_median'),
            'controller_setup_once_update_us_mean': dig(fig, 'controller', 'setup-once',
                                                        'update_us', 'mean'),
            'controller_setup_once_speedup': dig(fig, 'controller_setup_once_speedup')}


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    pl, dg = fig['plant'], fig['diagnosis']
    rf = pl['plantsim_realtime_factor']
    out = [(f'PlantSim alone ({pl["scenario"]}, speed-following driver), x real time',
            f'{rf:.1f}x', 'target 20x', f'{rf / 20:.2f}'),
           ('vehicle integrator alone (1 ms steps), x real time',
            f'{pl["vehicle_integrator_realtime_factor"]:.1f}x', '', ''),
           ('FaultDiagnoser.update alone (recorded noisy samples), us per update median; '
            'single-call p50 / p99', f'{dg["us_per_update_median"]:.1f}; '
            f'{dg["single_call_us"]["p50"]:.1f} / {dg["single_call_us"]["p99"]:.1f}',
            '5000 us period', f'{dg["us_per_update_median"] / 5000:.4f}')]
    base = fig['controller']['setup-once']
    for label, r in fig['controller'].items():
        u, a = r['update_us'], r['allocation_us']
        out.append((f'controller update replayed, {label}: us mean / p50 / p99; allocation mean; '
                    'iterations mean', f'{u["mean"]:.1f} / {u["p50"]:.1f} / {u["p99"]:.1f}; '
                    f'{a["mean"]:.1f}; {r["iterations_mean"]:.1f}',
                    f'setup-once {base["update_us"]["mean"]:.1f}',
                    f'{u["mean"] / base["update_us"]["mean"]:.2f}'))
    return out
