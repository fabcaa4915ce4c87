"""``twin bench skin``: both deformation methods run and are reported (slow: renders)."""
import json

import pytest
from click.testing import CliRunner

from twin.cli import main

pytestmark = pytest.mark.slow


def test_bench_skin_reports_both_methods(tmp_path):
    out = tmp_path / "skin.json"
    res = CliRunner().invoke(main, ["bench", "skin", "--out", str(out), "--frames", "2", "--repeats", "1"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert set(d["fps"]) == {"skin", "vertex_update", "no_pedestrians"}
    assert d["pedestrians"] == 3 and d["skin_vertices_each"] > 5_000
    assert d["vertex_update_numpy_skinning_ms_per_pedestrian"] > 0 and d["chosen"] == "skin"


def test_bench_skin_refuses_bad_frames(tmp_path):
    res = CliRunner().invoke(main, ["bench", "skin", "--out", str(tmp_path / "x.json"), "--frames", "0"])
    assert res.exit_code == 2 and "--frames" in res.output
    assert not (tmp_path / "x.json").exists()
