import pytest

from twin.scenarios.braking import BrakeScenario, scene_for
from twin.sim import Twin


@pytest.fixture(scope="session")
def paper_twin():
    """One twin built for the paper scenario, reused by the runs that share its scene."""
    return Twin(scene_for(BrakeScenario()))
