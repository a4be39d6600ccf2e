import pytest

from sim.scenario import load_scenario
from trainer.config import load_config


@pytest.fixture(scope="session")
def cfg():
    return load_config()


@pytest.fixture(scope="session")
def hallway():
    return load_scenario("hallway")
