#!/usr/bin/env python3
"""Benchmark: microseconds per controller update (SMC + OSQP allocation), set-up once vs per call.

Records the controller's inputs (sensor samples, driver reference, diagnosis outputs) along one
closed-loop run of a scenario (default j-turn with its rr fault, so both the nominal and the
reconfigured allocation are exercised), then replays them into fresh controllers:

* ``setup-once``: the OSQP problem is set up in the constructor; each cycle updates P, q and the
  bounds and solves warm-started (the production path);
* ``per-call``: a new OSQP problem is set up and solved every cycle (cold start).

Prints mean / median / p99 microseconds per FaultTolerantController.update() and per allocation
(OSQP update + solve), and mean iterations; --json FILE writes the numbers.

    scripts/bench_controller.py [--scenario j-turn] [--repeat 3] [--json FILE]
"""

import argparse
import dataclasses
import json
import sys
import time

from _srcpath import add_source_paths


def record(scenario_name: str):
    """Closed-loop run of the ftc controller; returns the controller inputs per cycle."""
    from fourwia_diagnosis.estimator import FaultDiagnoser
    from fourwia_ftc import FaultTolerantController, load_controller_config
    from fourwia_model.params import load_vehicle_params
    from fourwia_model.tire import load_tire_model
    from fourwia_plant.scenarios import load_scenario
    from fourwia_plant.sim import PlantSim

    try:
        from fourwia_diagnosis.config import load_diagnosis_config
        dcfg = load_diagnosis_config()
    except OSError:
        from fourwia_diagnosis.config import DiagnosisConfig
        dcfg = DiagnosisConfig()
    scn = load_scenario(scenario_name)
    if scn.constant_torque_nm is not None:
        raise ValueError(f'{scenario_name} is a constant-torque scenario: no controller to time')
    params, tire = load_vehicle_params(), load_tire_model()
    sim = PlantSim(scn)
    diagnoser = FaultDiagnoser(params, tire, dcfg, sim.control_dt)
    ctrl = FaultTolerantController(params, tire, load_controller_config(), sim.control_dt)
    sample, diag, inputs = sim.reset(), None, []
    for _ in range(int(round(scn.duration_s / sim.control_dt))):
        v_des, delta = sim.driver_reference()
        inputs.append((sample, v_des, delta, diag))
        out = ctrl.update(sample, v_des, delta, diag)
        sample = sim.step(out.u)
        diag = diagnoser.update(sample, out.u)
    return params, tire, sim.control_dt, inputs


def replay(params, tire, dt, inputs, setup_once: bool, mode: str = 'ftc') -> dict:
    """Feed the recorded inputs to a fresh controller; time each update."""
    from fourwia_ftc import FaultTolerantController, load_controller_config

    # this benchmark is about OSQP's set-up cost: solve with OSQP whatever the default solver
    cfg = dataclasses.replace(load_controller_config(), alloc_solver='osqp')
    ctrl = FaultTolerantController(params, tire, cfg, dt, mode=mode, setup_once=setup_once)
    upd, alloc, iters, fallbacks = [], [], [], 0
    cpu0 = time.process_time()
    for sample, v_des, delta, diag in inputs:
        t0 = time.perf_counter()
        out = ctrl.update(sample, v_des, delta, diag)
        upd.append(time.perf_counter() - t0)
        alloc.append(out.solve_time_s)
        iters.append(out.iterations)
        fallbacks += out.fallback is not None
    cpu_s = (time.process_time() - cpu0) / len(inputs)
    return {'update_s': upd, 'alloc_s': alloc, 'iterations': iters, 'fallbacks': fallbacks,
            'cpu_s': cpu_s}


def _stats(values, scale=1e6):
    vals = sorted(v * scale for v in values)
    n = len(vals)
    return {'mean': sum(vals) / n, 'median': vals[n // 2], 'p99': vals[min(n - 1, int(0.99 * n))]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='bench_controller.py',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--scenario', default='j-turn')
    parser.add_argument('--repeat', type=int, default=3, help='replays per variant (best kept)')
    parser.add_argument('--json', metavar='FILE')
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error('--repeat must be >= 1')
    add_source_paths(prefer_source=True)
    try:
        params, tire, dt, inputs = record(args.scenario)
    except ValueError as exc:
        sys.stderr.write(f'bench_controller.py: error: {exc}\n')
        return 2
    results = {}
    for label, once, mode in (('setup-once', True, 'ftc'), ('per-call', False, 'ftc'),
                              ('open-loop (no solver)', True, 'open-loop')):
        best = None
        for _ in range(args.repeat):
            r = replay(params, tire, dt, inputs, once, mode)
            if best is None or sum(r['update_s']) < sum(best['update_s']):
                best = r
        results[label] = {
            'update_us': _stats(best['update_s']),
            'allocation_us': _stats(best['alloc_s']),
            'iterations_mean': sum(best['iterations']) / len(best['iterations']),
            'iterations_max': max(best['iterations']),
            'fallbacks': best['fallbacks'],
            'cycles': len(best['update_s']),
            'cpu_us_per_update': best['cpu_s'] * 1e6,
        }
    budget_us = dt * 1e6
    print(f'controller update, {args.scenario} inputs replayed ({len(inputs)} cycles at '
          f'{1.0 / dt:.0f} Hz, budget {budget_us:.0f} us per cycle)')
    print('(wall-clock per update; "cpu" = process CPU time per update, steadier on a shared '
          'machine)')
    print(f'{"variant":24s} {"update mean":>12s} {"median":>8s} {"p99":>8s} {"cpu":>8s} '
          f'{"alloc mean":>11s} {"iters":>6s} {"max":>5s} {"fallbacks":>9s}')
    for label, r in results.items():
        u, a = r['update_us'], r['allocation_us']
        print(f'{label:24s} {u["mean"]:10.1f}us {u["median"]:6.1f}us {u["p99"]:6.1f}us '
              f'{r["cpu_us_per_update"]:6.1f}us {a["mean"]:9.1f}us {r["iterations_mean"]:6.1f} '
              f'{r["iterations_max"]:5d} {r["fallbacks"]:9d}')
    once, per = results['setup-once'], results['per-call']
    print(f'set-up once is {per["update_us"]["mean"] / once["update_us"]["mean"]:.1f}x faster '
          f'per update than setting OSQP up per call')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump({'scenario': args.scenario, 'control_dt_s': dt, 'results': results}, fh,
                      indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
