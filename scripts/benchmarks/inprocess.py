"""Part inprocess: the in-process closed loop, x real time, and the share of each call in it.

1. fourwia_eval.closed_loop.run_scenario (the loop of scripts/simulate.py, j-turn at 200 Hz,
   logging and scoring included): simulated s per wall s, and its summary (the reference of the
   lockstep part's graph-equals-in-process check);
2. the same function again with a timer on each call (benchmarks.loop): plant (PlantSim.step +
   driver reference), diagnosis (FaultDiagnoser.update), controller (FaultTolerantController.
   update; inside it the SMC law and the reference model + terms) and allocation
   (ControlOutput.solve_time_s). Shares are of the four calls' total; ``loop_overhead`` is the
   part of the loop's wall time spent around them (pairing, fault memory, logging).
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from . import loop
from .common import SCENARIO, dig, say, stats_us


def duration(quick: bool) -> float:
    return 5.0 if quick else 10.0


def run(quick: bool, results: dict[str, Any]) -> dict[str, Any]:
    from fourwia_eval.closed_loop import run_scenario

    dur = duration(quick)
    say(f'inprocess: closed loop, {SCENARIO} {dur:g} s at 200 Hz')
    out: dict[str, Any] = {'scenario': SCENARIO, 'duration_s': dur, 'control_dt_s': 0.005}
    t0 = time.perf_counter()
    _, summary = run_scenario(SCENARIO, 'ftc', None, None, dur)
    out['run_scenario_wall_incl_scoring_s'] = time.perf_counter() - t0
    out['run_scenario_realtime_factor'] = summary['performance']['realtime_factor']
    out['summary'] = summary
    rec = loop.recorded(dur)
    ctrl_only = [c - a for c, a in zip(rec.controller, rec.allocation)]
    shares = {'plant': rec.plant, 'diagnosis': rec.diagnosis,
              'controller_excl_allocation': ctrl_only, 'allocation': rec.allocation}
    cores = sum(sum(v) for v in shares.values())
    out['loop_realtime_factor'] = rec.sim_s / cores      # the four calls alone
    out['loop_wall_s'] = rec.wall_s
    out['cores_s'] = cores
    out['breakdown'] = {k: {'share': sum(v) / cores, 'us_per_cycle': stats_us(v)}
                        for k, v in shares.items()}
    out['breakdown']['loop_overhead'] = {'share': (rec.wall_s - cores) / rec.wall_s}
    out['diagnosis_update_us'] = stats_us(rec.diagnosis)
    out['controller_update_us'] = stats_us(rec.controller)
    out['smc_update_us'] = stats_us(rec.smc)
    out['reference_and_terms_us'] = stats_us(rec.model)
    out['plant_step_us'] = stats_us(rec.plant)
    out['allocation_in_loop_us'] = stats_us(rec.allocation)
    out['inprocess_realtime_factor'] = out['run_scenario_realtime_factor']
    say(f'   run_scenario {out["inprocess_realtime_factor"]:.1f}x real time, its cores alone '
        f'{out["loop_realtime_factor"]:.1f}x')
    return out


def headline(fig: dict[str, Any]) -> dict[str, Any]:
    return {'inprocess_realtime_factor': dig(fig, 'inprocess_realtime_factor'),
            'diagnosis_update_us_p50': dig(fig, 'diagnosis_update_us', 'p50'),
            'smc_update_us_p50': dig(fig, 'smc_update_us', 'p50'),
            'controller_update_us_p50': dig(fig, 'controller_update_us', 'p50')}


def rows(fig: dict[str, Any], results: dict[str, Any]) -> list[tuple]:
    nan = math.nan
    rf = fig['inprocess_realtime_factor']
    out = [(f'in-process closed loop ({SCENARIO}, run_scenario), x real time', f'{rf:.1f}x',
            'target 20x', f'{rf / 20:.2f}'),
           ('in-process cores alone (plant + diagnosis + controller calls of that loop), x real '
            'time', f'{fig["loop_realtime_factor"]:.1f}x', '', '')]
    for k, v in fig['breakdown'].items():
        us = v.get('us_per_cycle', {}).get('mean', nan)
        name = (f'  share of the cores: {k}' if k != 'loop_overhead' else
                '  share of the loop wall time around the cores (pairing, memory, logging)')
        out.append((name, f'{100 * v["share"]:.0f} %',
                    f'{us:.0f} us/cycle (mean)' if math.isfinite(us) else '', ''))
    d, c = fig['diagnosis_update_us'], fig['controller_update_us']
    smc, model = fig['smc_update_us'], fig['reference_and_terms_us']
    out += [('diagnosis update (4 wheels), us p50 / p99', f'{d["p50"]:.0f} / {d["p99"]:.0f}',
             '5000 us period', f'{d["p50"] / 5000:.3f}'),
            ('SMC update (eqs. 41-45), us p50 / p99', f'{smc["p50"]:.1f} / {smc["p99"]:.1f}',
             '5000 us period', f'{smc["p50"] / 5000:.4f}'),
            ('reference model + equivalent-control terms, us p50 / p99',
             f'{model["p50"]:.0f} / {model["p99"]:.0f}', '', ''),
            ('controller update (all, with allocation), us p50 / p99',
             f'{c["p50"]:.0f} / {c["p99"]:.0f}', '5000 us period', f'{c["p50"] / 5000:.3f}')]
    return out


def profile(duration_s: float = 10.0, top: int = 40) -> None:
    """cProfile of run_scenario (j-turn, no reference path): top functions by own and
    cumulative time, and the callees of the three updates."""
    import cProfile
    import pstats

    from fourwia_eval.closed_loop import run_scenario

    run_scenario(SCENARIO, 'ftc', None, None, 0.1, reference_path=None)   # imports, YAML
    prof = cProfile.Profile()
    prof.enable()
    run_scenario(SCENARIO, 'ftc', None, None, duration_s, reference_path=None)
    prof.disable()
    st = pstats.Stats(prof, stream=sys.stdout)
    st.sort_stats('tottime').print_stats(top)
    st.sort_stats('cumulative').print_stats(top)
    st.print_callees(r'estimator.py:\d+\((update|_core)\)')
    st.print_callees(r'controller.py:\d+\(update\)')
    st.print_callees(r'allocation.py:\d+\(allocate\)')
