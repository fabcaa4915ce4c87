"""pytest plugin (entry point ``pytest11``: ``twin``): Euro NCAP scenarios as regression tests.

Fixtures
--------
``twin_scenario``
    A callable ``twin_scenario(path, perception=None, aeb=True, seed=0, detector=None, detector_class=None,
    box3d=None, **params) -> ScenarioResult``:
    one concrete run of an OpenSCENARIO file (or a one-combination variation file) with the parameters
    given as keywords, e.g. ``twin_scenario("assets/ncap/…/CPNA.xosc", Ego_speed_kph=40)``. Relative
    paths resolve against the test's own folder first, then the pytest root.
``twin_lane``
    A callable ``twin_lane(maneuver="keep", lateral_controller=None, **config) -> LaneResult``: one lateral run
    (``twin lane``; ``config`` are :class:`~twin.scenarios.lane.LaneScenario` fields such as ``road="curved"``,
    ``speed_mps=20``, ``perception="camera"``) with the paper's lateral controller or the factory
    ``lateral_controller`` (``module:factory``, :mod:`controllers.lateral_plugin`). ``LaneResult.metrics`` is the
    run's ``metrics.json`` content and ``passed`` its verdict; ``run`` the :class:`~twin.scenarios.lane.LaneRun`.
``twin_case``
    One combination of a variation file named by the test's marker (below); use it with
    ``twin_scenario(twin_case.scenario_file, **twin_case.params)``.

Marker
------
``@pytest.mark.twin_variation("…/Variations/StandardRange/CPNA.xosc")`` parametrises a test that takes
``twin_case`` over every combination of that variation file (ids such as ``Ego_speed_kph:40-ImpactLocation:25-…`` naming the parameters that vary, which ``-k`` can select).

Option
------
``--twin-perception truth|noisy|camera`` sets the default perception of ``twin_scenario`` (default: truth).
``--twin-detector PATH|coco-ssdlite``, ``--twin-detector-class NAME|INDEX`` and ``--twin-box3d PATH`` set the
camera's default models (as ``twin scenario run --detector/--detector-class/--box3d``; default: the shipped
ones); a bad file fails the run with a :class:`~twin.sensors.models.ModelOptionError` naming the option.

Loading the plugin imports nothing of the simulator; the first run does.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import pytest

PERCEPTIONS = ("truth", "noisy", "camera")
"""Allowed values of ``--twin-perception``."""


@dataclass(frozen=True)
class ScenarioResult:
    """What ``twin_scenario`` returns: the run's flat metrics and its verdict."""

    metrics: dict
    verdict: dict = field(default_factory=dict)

    @property
    def collision(self) -> bool:
        """Whether the car touched the pedestrian."""
        return bool(self.metrics.get("collision"))


@dataclass(frozen=True)
class LaneResult:
    """What ``twin_lane`` returns: the run's metrics (as in ``metrics.json``) and the run itself."""

    metrics: dict
    run: object = None

    @property
    def passed(self) -> bool:
        """The run's verdict (``metrics["pass"]``: in the lane, inside the cones, settled)."""
        return bool(self.metrics.get("pass"))


@dataclass(frozen=True)
class VariationCase:
    """One combination of a variation file."""

    scenario_file: Path
    params: dict

    def __str__(self) -> str:
        return "-".join(f"{k}:{v}" for k, v in self.params.items())


def pytest_addoption(parser) -> None:  # noqa: D103 - pytest hook
    group = parser.getgroup("twin", "MKZ twin scenario runs")
    group.addoption("--twin-perception", default="truth", choices=PERCEPTIONS,
                    help="default perception of the twin_scenario fixture (truth, noisy or camera)")
    group.addoption("--twin-detector", default=None, metavar="PATH|coco-ssdlite",
                    help="the camera's detector in twin_scenario runs (default: the shipped one)")
    group.addoption("--twin-detector-class", default=None, metavar="NAME|INDEX",
                    help="the detector's pedestrian class in twin_scenario runs (default: person)")
    group.addoption("--twin-box3d", default=None, metavar="PATH",
                    help="the camera's 3D-box network in twin_scenario runs (default: the shipped one)")


def pytest_configure(config) -> None:  # noqa: D103 - pytest hook
    config.addinivalue_line("markers", "twin_variation(path): run the test once per combination of an "
                                       "OpenSCENARIO variation file (fixture twin_case)")


def _resolve(path, base: Path, root: Path) -> Path:
    p = Path(path)
    if p.is_absolute():
        return p
    for cand in (base / p, root / p):
        if cand.exists():
            return cand
    return base / p


def _case_id(params: dict, varied) -> str:
    """``name:value`` of the parameters that take more than one value in the file (paths by their stem)."""
    return "-".join(f"{k}:{Path(str(params[k])).stem if '/' in str(params[k]) else params[k]}"
                    for k in varied if k in params)


def pytest_generate_tests(metafunc) -> None:  # noqa: D103 - pytest hook
    marker = metafunc.definition.get_closest_marker("twin_variation")
    if marker is None or "twin_case" not in metafunc.fixturenames:
        return
    from twin.scenarios.ncap.variations import read_variation
    path = _resolve(marker.args[0], Path(str(metafunc.definition.fspath)).parent, metafunc.config.rootpath)
    var = read_variation(path)
    cases = [VariationCase(var.scenario_file, dict(c)) for c in var.combinations]
    varied = [k for k in var.parameters if len({str(c.params.get(k)) for c in cases}) > 1]
    ids = [_case_id(c.params, varied) for c in cases]
    metafunc.parametrize("twin_case", cases, ids=ids)


@pytest.fixture
def twin_case(request) -> VariationCase:
    """One combination of the ``twin_variation`` marker's file (set by ``pytest_generate_tests``)."""
    param = getattr(request, "param", None)
    if param is None:
        raise pytest.UsageError("twin_case needs @pytest.mark.twin_variation(path) on the test")
    return param


@pytest.fixture
def twin_scenario(request):
    """Run one concrete scenario: ``twin_scenario(path, perception=None, aeb=True, seed=0, **params)``."""
    base = Path(str(request.node.fspath)).parent
    root = request.config.rootpath
    default_perception = request.config.getoption("--twin-perception")

    def run(path, perception: Optional[str] = None, aeb: bool = True, seed: int = 0, detector: Optional[str] = None,
            detector_class=None, box3d: Optional[str] = None, **params) -> ScenarioResult:
        from twin.scenarios.ncap.runner import run_concrete, verdict_of
        from twin.sensors.models import ModelChoice
        choice = ModelChoice(detector or request.config.getoption("--twin-detector"),
                             detector_class if detector_class is not None
                             else request.config.getoption("--twin-detector-class"),
                             box3d or request.config.getoption("--twin-box3d"))
        metrics = run_concrete(_resolve(path, base, root), params or None,
                               perception=perception or default_perception, aeb=aeb, seed=seed,
                               models=None if choice.is_default else choice)
        return ScenarioResult(metrics, verdict_of(metrics))

    return run


@pytest.fixture
def twin_lane():
    """Run one lateral manoeuvre: ``twin_lane(maneuver="keep", lateral_controller=None, **config)``."""

    def run(maneuver: str = "keep", lateral_controller: Optional[str] = None, **config) -> LaneResult:
        from twin.scenarios.lane import LaneScenario, lane_metrics, run_lane
        cfg = LaneScenario(maneuver=maneuver, lateral_controller=lateral_controller, **config)
        result = run_lane(cfg)
        return LaneResult(lane_metrics(result), result)

    return run
