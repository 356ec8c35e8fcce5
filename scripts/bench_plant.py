#!/usr/bin/env python3
"""Benchmark: how many times faster than real time the fourwia plant runs in-process.

Runs PlantSim (vehicle + motors + faults + sensors + driver model) on a scenario with the
equal-torque speed-following driver and prints the real-time factor (simulated s / wall s), for
the full PlantSim loop and for the bare vehicle integrator.

Usage: python3 scripts/bench_plant.py [--scenario j-turn] [--duration 10] [--integration-dt 0.001]
"""

import argparse
import sys
import time

from _srcpath import add_source_paths

add_source_paths()

from fourwia_plant.scenarios import load_scenario  # noqa: E402
from fourwia_plant.sim import PlantSim, speed_following_torques  # noqa: E402
from fourwia_plant.vehicle import VehicleModel, VehicleState  # noqa: E402


def bench_plantsim(scenario_name: str, duration_s: float, integration_dt: float,
                   control_dt: float) -> float:
    """Return the real-time factor of the PlantSim loop (best of 3)."""
    sc = load_scenario(scenario_name)
    best = 0.0
    for _ in range(3):
        sim = PlantSim(sc, control_dt=control_dt, integration_dt=integration_dt)
        sample = sim.reset()
        p = sim.params
        n = int(round(duration_s / control_dt))
        t0 = time.perf_counter()
        for _ in range(n):
            v_des, _delta = sim.driver_reference(sample.t_s)
            u = speed_following_torques(v_des, sample.vx_mps, p, sc.desired_accel(sample.t_s))
            sample = sim.step(u)
        wall = time.perf_counter() - t0
        best = max(best, duration_s / wall)
    return best


def bench_vehicle(duration_s: float, integration_dt: float) -> float:
    """Return the real-time factor of the bare vehicle integrator (best of 3)."""
    sim = PlantSim(load_scenario('j-turn'))
    vm = VehicleModel(sim.params, sim.tire, 0.8)
    best = 0.0
    n = int(round(duration_s / integration_dt))
    gains = [30.0] * 4

    def gains_fn(_t: float) -> list:
        return gains

    for _ in range(3):
        st = VehicleModel.pack(VehicleState.rolling(10.0, sim.params.r_eff_m))
        t0 = time.perf_counter()
        vm.integrate(st, [2.0] * 4, 0.03, gains_fn, integration_dt, n)
        wall = time.perf_counter() - t0
        best = max(best, duration_s / wall)
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='j-turn')
    parser.add_argument('--duration', type=float, default=10.0, help='simulated seconds')
    parser.add_argument('--integration-dt', type=float, default=0.001, help='s')
    parser.add_argument('--control-dt', type=float, default=0.005, help='s')
    args = parser.parse_args()
    rtf_sim = bench_plantsim(args.scenario, args.duration, args.integration_dt, args.control_dt)
    rtf_veh = bench_vehicle(args.duration, args.integration_dt)
    print(f'scenario {args.scenario}: {args.duration:g} s simulated, integration step '
          f'{args.integration_dt * 1e3:g} ms, control period {args.control_dt * 1e3:g} ms')
    print(f'PlantSim (vehicle + motors + sensors + driver): {rtf_sim:.1f}x real time')
    print(f'vehicle integrator alone:                       {rtf_veh:.1f}x real time')
    print(f'target >= 20x: {"met" if rtf_sim >= 20.0 else "NOT met"}')
    return 0 if rtf_sim >= 20.0 else 1


if __name__ == '__main__':
    sys.exit(main())
