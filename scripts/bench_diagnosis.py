#!/usr/bin/env python3
"""Benchmark: microseconds per FaultDiagnoser.update (all four wheels) at 200 Hz.

Feeds pre-recorded sensor samples of a diag-unknown-mu run (default sensor noise) to a fresh
diagnoser, so only the diagnosis update is timed (no plant). Prints the median and the 99th
percentile over repeats.

Usage: python3 scripts/bench_diagnosis.py [--samples 1200] [--repeats 5]
"""

import argparse
import statistics
import sys
import time

from _srcpath import add_source_paths

add_source_paths()

import numpy as np  # noqa: E402

from fourwia_diagnosis.config import load_diagnosis_config  # noqa: E402
from fourwia_diagnosis.estimator import FaultDiagnoser  # noqa: E402
from fourwia_model.tire import load_tire_model  # noqa: E402
from fourwia_plant.scenarios import load_scenario  # noqa: E402
from fourwia_plant.sensors import load_sensor_model  # noqa: E402
from fourwia_plant.sim import PlantSim  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--samples', type=int, default=1200, help='samples per repeat (200 Hz)')
    parser.add_argument('--repeats', type=int, default=5, help='number of repeats')
    args = parser.parse_args(argv)
    sim = PlantSim(load_scenario('diag-unknown-mu'), sensors=load_sensor_model(preset='default'),
                   rng_seed=3)
    sim.reset()
    u = np.full(4, 90.0 / sim.params.k0)
    samples = [sim.step(u) for _ in range(args.samples)]
    cfg = load_diagnosis_config()
    tire = load_tire_model()
    per_update = []
    for _ in range(args.repeats):
        diag = FaultDiagnoser(sim.params, tire, cfg, sim.control_dt)
        t0 = time.perf_counter()
        for smp in samples:
            diag.update(smp, u)
        per_update.append(1e6 * (time.perf_counter() - t0) / len(samples))
    single = []
    diag = FaultDiagnoser(sim.params, tire, cfg, sim.control_dt)
    for smp in samples:
        t0 = time.perf_counter()
        diag.update(smp, u)
        single.append(1e6 * (time.perf_counter() - t0))
    single.sort()
    p99 = single[int(0.99 * (len(single) - 1))]
    print(f'FaultDiagnoser.update, 4 wheels: median {statistics.median(per_update):.1f} us per '
          f'update over {args.repeats} x {args.samples} samples (best {min(per_update):.1f} us); '
          f'single-call p50 {single[len(single) // 2]:.1f} us, p99 {p99:.1f} us; budget at 200 Hz '
          f'is 5000 us')
    return 0


if __name__ == '__main__':
    sys.exit(main())
