"""Shared fixtures: nominal vehicle parameters, tire model (fourwia_model), controller config."""

import pytest

from fourwia_ftc import load_controller_config
from fourwia_model.params import load_vehicle_params
from fourwia_model.tire import load_tire_model


@pytest.fixture(scope='session')
def params():
    return load_vehicle_params()


@pytest.fixture(scope='session')
def tire():
    return load_tire_model()


@pytest.fixture(scope='session')
def config():
    return load_controller_config()
