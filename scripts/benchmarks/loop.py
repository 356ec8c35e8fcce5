"""The in-process closed loop (fourwia_eval.closed_loop.run_scenario) with a timer on each call.

The loop timed is run_scenario's own, not a copy: while it runs, the methods below are wrapped
at class level by timers (a wrapper costs ~0.2 us, counted in the call) and restored after:

* plant: PlantSim.driver_reference + PlantSim.step;
* diagnosis: FaultDiagnoser.update;
* controller: FaultTolerantController.update, and inside it SlidingModeController.control (the
  SMC law, eqs. 41-45) and ReferenceModel.update + VehicleTerms.evaluate (the reference model and
  the equivalent-control terms; the scoring reference model outside the update is not counted);
* allocation: each update's ControlOutput.solve_time_s.

What is left of the loop's wall time is run_scenario's own work around the cores (the stamp
pairing and fault memory of the nodes, logging, the scoring reference model). The timed run
scores against no reference path (``reference_path=None``: no second, fault-free run).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from typing import Any, Callable, Iterator

from .common import SCENARIO

CONTROL_DT_S = 0.005


@dataclasses.dataclass
class LoopRecord:
    """What one timed run of the loop measured and saw (times in s, one entry per cycle)."""

    wall_s: float         # run_scenario's loop (its performance.realtime_factor), scoring excluded
    sim_s: float
    control_dt_s: float
    plant: list
    diagnosis: list
    controller: list
    allocation: list
    smc: list
    model: list
    inputs: list          # (sample, v_des, delta, diag) handed to the controller
    outputs: list         # ControlOutput of each cycle
    params: Any           # the loop controller's constructor arguments: nominal VehicleParams,
    tire: Any             # TireModel, ControllerConfig (for replays into fresh controllers)
    config: Any


@contextlib.contextmanager
def _wrapped(patches: list[tuple[type, str, Callable]]) -> Iterator[None]:
    """Replace cls.name by make(original) for each (cls, name, make); restore on exit."""
    saved = [(cls, name, cls.__dict__[name]) for cls, name, _ in patches]
    try:
        for cls, name, make in patches:
            setattr(cls, name, make(cls.__dict__[name]))
        yield
    finally:
        for cls, name, original in saved:
            setattr(cls, name, original)


def run(duration_s: float, scenario: str = SCENARIO) -> LoopRecord:
    """Run run_scenario(scenario, 'ftc', duration_s) once with the timers on."""
    from fourwia_diagnosis.estimator import FaultDiagnoser
    from fourwia_eval.closed_loop import run_scenario
    from fourwia_ftc.controller import FaultTolerantController
    from fourwia_ftc.reference import ReferenceModel
    from fourwia_ftc.smc import SlidingModeController, VehicleTerms
    from fourwia_plant.sim import PlantSim

    pc = time.perf_counter
    times: dict[str, list] = {k: [] for k in ('step', 'reference', 'diagnosis', 'controller',
                                              'smc', 'model')}
    inputs: list = []
    outputs: list = []
    inside = [False]       # in FaultTolerantController.update
    built: list = []       # (params, tire, config) of the loop's controller

    def timer(key: str, only_inside: bool = False) -> Callable:
        store = times[key]

        def make(fn: Callable) -> Callable:
            def wrapper(*args, **kwargs):
                if only_inside and not inside[0]:
                    return fn(*args, **kwargs)
                t0 = pc()
                out = fn(*args, **kwargs)
                store.append(pc() - t0)
                return out
            return wrapper
        return make

    def controller(fn: Callable) -> Callable:
        store = times['controller']

        def wrapper(self, sample, desired_speed_mps, driver_delta_rad, diag=None):
            inside[0] = True
            t0 = pc()
            try:
                out = fn(self, sample, desired_speed_mps, driver_delta_rad, diag)
            finally:
                inside[0] = False
            store.append(pc() - t0)
            inputs.append((sample, desired_speed_mps, driver_delta_rad, diag))
            outputs.append(out)
            return out
        return wrapper

    def constructor(fn: Callable) -> Callable:
        def wrapper(self, params, tire, config=None, *args, **kwargs):
            fn(self, params, tire, config, *args, **kwargs)
            built.append((params, tire, self.cfg))
        return wrapper

    patches = [(PlantSim, 'step', timer('step')),
               (PlantSim, 'driver_reference', timer('reference')),
               (FaultDiagnoser, 'update', timer('diagnosis')),
               (FaultTolerantController, '__init__', constructor),
               (FaultTolerantController, 'update', controller),
               (SlidingModeController, 'control', timer('smc')),
               (ReferenceModel, 'update', timer('model', only_inside=True)),
               (VehicleTerms, 'evaluate', timer('model', only_inside=True))]
    with _wrapped(patches):
        _, summary = run_scenario(scenario, 'ftc', None, None, duration_s,
                                  control_dt=CONTROL_DT_S, reference_path=None)
    wall = duration_s / summary['performance']['realtime_factor']
    # one driver reference per step (the last one, after the final step, has no step)
    plant = [a + b for a, b in zip(times['reference'], times['step'])]
    # reference.update and terms.evaluate both run once per update: pair them
    model = [a + b for a, b in zip(times['model'][0::2], times['model'][1::2])]
    (params, tire, config), = built
    return LoopRecord(wall, duration_s, CONTROL_DT_S, plant, times['diagnosis'],
                      times['controller'], [o.solve_time_s for o in outputs], times['smc'],
                      model, inputs, outputs, params, tire, config)


_SHARED: dict[float, LoopRecord] = {}


def recorded(duration_s: float) -> LoopRecord:
    """One timed, recorded run of the loop (j-turn, duration_s), shared by the parts of one
    bench run (inprocess, cores, allocation)."""
    if duration_s not in _SHARED:
        _SHARED[duration_s] = run(duration_s)
    return _SHARED[duration_s]
