"""Bring your own longitudinal controller (``--controller module:factory``)."""
import json
import math

import pytest

from controllers.dbw import CmdType, DbwCommand, PedalCommand
from controllers.longitudinal import LongitudinalConfig, LongitudinalPD, RangeMeasurement
from controllers.plugin import ControllerSpecError, load_factory, make_longitudinal

USER_MODULE = '''
from controllers.dbw import CmdType, DbwCommand, PedalCommand

MADE = []


class BangBang:
    """Full brake pedal once the range is below 20 m; nothing before."""

    def __init__(self, config):
        self.config = config

    def update(self, measurement, ego_speed_mps, time_s):
        if measurement is not None and measurement.distance_m < 20.0:
            return DbwCommand(brake=PedalCommand(CmdType.PEDAL, 0.5))
        return DbwCommand()


def make(config):
    MADE.append(config)
    return BangBang(config)


def broken(config):
    return 42
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_ctl.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "my_ctl"
    import sys
    sys.modules.pop("my_ctl", None)


@pytest.mark.parametrize("spec, message", [
    ("my_ctl", "not of the form module:factory"), ("no_such_module_xyz:make", "cannot be imported"),
    ("my_ctl:nope", "has no attribute 'nope'"), ("my_ctl:MADE", "is not callable"),
])
def test_bad_specs_say_what_is_wrong(user_module, spec, message):
    with pytest.raises(ControllerSpecError, match=message):
        load_factory(spec)


def test_factory_gets_the_config_and_bare_commands_are_wrapped(user_module):
    cfg = LongitudinalConfig()
    ctl = make_longitudinal(cfg, "my_ctl:make")
    import my_ctl
    assert my_ctl.MADE == [cfg]
    far = ctl.update(RangeMeasurement(30.0, 0.0), 8.0, 0.0)
    assert not far.braking and far.command.brake.cmd_type == CmdType.NONE and math.isnan(far.force_n)
    near = ctl.update(RangeMeasurement(15.0, 1.0), 8.0, 1.0)
    assert near.braking and near.command.brake == PedalCommand(CmdType.PEDAL, 0.5)
    assert ctl.update(RangeMeasurement(30.0, 2.0), 8.0, 2.0).braking        # braking latches, as the PD's
    assert isinstance(make_longitudinal(cfg), LongitudinalPD)
    with pytest.raises(ControllerSpecError, match="no update"):
        make_longitudinal(cfg, "my_ctl:broken")


def test_twin_brake_runs_the_users_controller(user_module, tmp_path):
    from click.testing import CliRunner
    from twin.cli import main
    out_paper, out_user = tmp_path / "paper", tmp_path / "user"
    r0 = CliRunner().invoke(main, ["brake", "--no-plots", "--out", str(out_paper)])
    r1 = CliRunner().invoke(main, ["brake", "--no-plots", "--controller", "my_ctl:make", "--out", str(out_user)])
    assert r0.exit_code == 0 and r1.exit_code == 0, r1.output
    paper = json.loads((out_paper / "metrics.json").read_text())
    user = json.loads((out_user / "metrics.json").read_text())
    assert user["config"]["controller"] == "my_ctl:make" and paper["config"]["controller"] is None
    assert user["brake_onset_gap_m"] == pytest.approx(20.0, abs=0.3)     # bang-bang at 20 m, not the PD's 16 m
    assert abs(paper["brake_onset_gap_m"] - 20.0) > 2.0
    assert not user["collision"] and user["final_gap_m"] > paper["final_gap_m"]


def test_scenario_run_takes_the_controller(user_module, tmp_path):
    from twin.scenarios.ncap.runner import run_concrete
    from pathlib import Path
    cpna = Path(__file__).resolve().parents[2] / "assets/ncap/OpenSCENARIO/NCAP/CA-FC_2026/CPNA.xosc"
    m = run_concrete(cpna, {"Ego_speed_kph": 20}, controller="my_ctl:make")
    assert m["brake_onset_time_s"] is not None and not m["collision"]
    import my_ctl
    assert my_ctl.MADE, "the factory was not called"


def test_bad_controller_option_is_refused(user_module):
    from click.testing import CliRunner
    from twin.cli import main
    res = CliRunner().invoke(main, ["brake", "--controller", "my_ctl:nope", "--out", "x"])
    assert res.exit_code == 2 and "--controller" in res.output and "has no attribute" in res.output
