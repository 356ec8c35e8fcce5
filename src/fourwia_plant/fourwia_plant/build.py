"""One way to build the simulated plant from run options, shared by every entry point.

``scripts/simulate.py`` (in-process), ``plant_node`` (the graph) and the tests all call
:func:`build_plant_sim`, so a scenario run in-process and through the graph starts from the
same plant, driver and sensor noise.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

from fourwia_model.params import VehicleParams
from fourwia_model.tire import load_tire_model

from .mismatch import plant_tires
from .motors import FaultSchedule, parse_faults
from .scenarios import Scenario, load_scenario
from .sensors import load_sensor_model
from .sim import PlantSim


def build_plant_sim(scenario: str | Scenario, *, mu: float | None = None,
                    faults: str | Sequence[str] | FaultSchedule | None = None,
                    driver_lag_s: float | None = None, control_dt: float = 0.005,
                    integration_dt: float = 0.001, seed: int = 0,
                    sensor_preset: str = 'default', plant_tire: str | None = None,
                    sensor_faults: str | Sequence[str] | None = None,
                    params: VehicleParams | None = None) -> PlantSim:
    """Build a PlantSim for a scenario with the command-line options of the project's scripts.

    :param scenario: a scenario name, a scenario YAML path, or a Scenario.
    :param mu: true friction override (None: the scenario's).
    :param faults: fault specs ('rr:0.3@2.3', a list of them, 'none') or a FaultSchedule;
        None keeps the scenario's default faults.
    :param driver_lag_s: switches the driver's corrective steering (eq. 47) on with this lag
        tau3; None: the driver does not correct (the steering is the scenario's alone).
    :param control_dt: control (and sensor) period, s.
    :param integration_dt: plant integration step, s.
    :param seed: sensor-noise seed.
    :param sensor_preset: 'default' (noisy) or 'perfect'.
    :param plant_tire: the plant's true tire as scale factors on the nominal one
        (fourwia_plant.mismatch, e.g. 'B=0.8,rear.D=1.2'); None: the nominal tire.
    :param sensor_faults: wheel-speed sensor faults ('rr:bias:1.5@3', a list of them).
    :param params: the plant's vehicle parameters (None: config/vehicle.yaml).
    :raises ValueError: unknown scenario, bad fault spec, inconsistent steps, bad preset, bad
        tire factors or sensor faults.
    """
    scn = load_scenario(scenario) if isinstance(scenario, str) else scenario
    driver = dict(scn.driver or {})
    if driver_lag_s is None:
        driver['enabled'] = False
    else:
        if driver_lag_s < 0:
            raise ValueError(f'driver lag must be >= 0 s, got {driver_lag_s}')
        driver['enabled'] = True
        driver['tau3_s'] = float(driver_lag_s)
    scn = dataclasses.replace(scn, driver=driver)
    if faults is None or isinstance(faults, FaultSchedule):
        schedule = faults
    else:
        schedule = parse_faults(faults)
    sensors = load_sensor_model(preset=sensor_preset)
    sensors.rate_hz = 1.0 / control_dt
    front, rear = plant_tires(plant_tire, load_tire_model())
    return PlantSim(scn, params=params, tire=front, tire_rear=rear, sensors=sensors, rng_seed=seed,
                    control_dt=control_dt, integration_dt=integration_dt, mu=mu,
                    faults=schedule, sensor_faults=sensor_faults)
