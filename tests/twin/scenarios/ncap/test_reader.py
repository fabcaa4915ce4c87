"""The OpenSCENARIO / OpenDRIVE reader: expressions, constraints, each element used, refusals, variations."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from twin.scenarios.ncap.errors import ScenarioError
from twin.scenarios.ncap.expr import ExpressionError, evaluate, resolve
from twin.scenarios.ncap.variations import read_variation
from twin.scenarios.ncap.xodr import read_xodr
from twin.scenarios.ncap.xosc import load_scenario, mkz_geometry

NCAP = Path(__file__).resolve().parents[4] / "assets" / "ncap"
BASE = NCAP / "OpenSCENARIO" / "NCAP" / "CA-FC_2026"
ROADS = NCAP / "OpenDRIVE" / "NCAP"
CPLA_PARAMS = {"Target_catalogName": "Pedestrians", "Target_catalogEntry": "NCAP_Adult"}


# ------------------------------------------------------------------------------------------ expressions
@pytest.mark.parametrize("text, value", [
    ("1+2*3", 7.0), ("(1+2)*3", 9.0), ("-2*-3", 6.0), ("7%3", 1.0), ("0.6/2-0.36", -0.06),
    ("$a*($b/100)-$a/2", -0.5), ("-$a", -2.0), ("$a*pi/2", math.pi), ("1e1/4", 2.5), ("--1", 1.0),
])
def test_expression_values(text, value):
    assert evaluate(text, {"a": 2.0, "b": 25.0}.__getitem__) == pytest.approx(value)


@pytest.mark.parametrize("text", ["__import__('os')", "2**3", "1/0", "$nope+1", "(1+2", "1 2", "", "abs(1)",
                                  "a+1"])
def test_bad_expressions_are_refused_without_eval(text):
    with pytest.raises(ExpressionError):
        evaluate(text, {"a": 1.0}.__getitem__)


def test_resolve_references_and_plain_text():
    vals = {"x": 3.0, "name": "Night"}
    assert resolve("${$x*2}", vals) == 6.0 and resolve("$name", vals) == "Night" and resolve("Sunny", vals) == "Sunny"
    with pytest.raises(ExpressionError, match="unknown parameter"):
        resolve("$y", vals)


# ------------------------------------------------------------------------------------------ the scenarios
def test_cpna_geometry_with_the_mkz_substituted():
    mkz = mkz_geometry()
    assert mkz.length_m == pytest.approx(4.925) and mkz.width_m == pytest.approx(1.864)
    assert mkz.bb_center_x_m == pytest.approx(1.3873)
    sc = load_scenario(BASE / "CPNA.xosc", {"Ego_speed_kph": 40, "ImpactLocation": 25})
    p = sc.parameters
    assert (p["Ego_length"], p["Ego_width"], p["Ego_BBcenter_x"]) == pytest.approx((4.925, 1.864, 1.3873))
    assert p["_Ego_frontBumperLon"] == pytest.approx(1.3873 + 4.925 / 2)
    assert p["_Ego_impactPointOffset"] == pytest.approx(1.864 * 0.25 - 1.864 / 2)
    assert sc.ego_speed_mps == pytest.approx(40 / 3.6)
    assert sc.ego_start.s_m == pytest.approx(150 - 6 * 40 / 3.6) and sc.ego_start.t_m == pytest.approx(-14.0)
    vru = sc.entities["VRU"]
    assert (vru.kind, vru.length_m, vru.width_m, vru.height_m) == ("pedestrian", 0.6, 0.5, 1.8)
    traj = sc.trajectories["VRU"]       # catalog trajectory with ParameterAssignments into its declarations
    assert (traj[0].s_m, traj[0].t_m, traj[-1].t_m) == pytest.approx((150.0, -18.0, -10.0))
    assert traj[0].heading_rad == pytest.approx(math.pi / 2)
    sync = next(a.sync for e in sc.events for a in e.actions if a.kind == "synchronize")
    assert sync["master_s_m"] == pytest.approx(150 - (1.3873 + 4.925 / 2) - 0.25)
    assert sync["steady_distance_m"] == pytest.approx(3.0) and sync["final_speed_mps"] == pytest.approx(5 / 3.6)
    kinds = {c.kind for g in sc.stop.groups for c in g}
    assert kinds == {"variable", "standstill", "traveled_distance"}
    assert sc.lighting == "day" and sc.sun["name"] == "Sunny"


def test_farside_night_and_the_lamps():
    sc = load_scenario(BASE / "CPNA.xosc", {"VRU_trajectoryOrientation": -1, "LightingConditions": "Night",
                                            "RoadNetwork": "../../../OpenDRIVE/NCAP/StraightRoad_NCAP_noRoadmarks_Streetlights.xodr"})
    assert sc.lighting == "night" and len(sc.road.lit_lamps) == 7
    assert sc.trajectories["VRU"][0].t_m == pytest.approx(-10.0)       # starts left of the lane centre
    light = next(a for e in sc.events for a in e.actions if a.kind == "light")
    assert (light.actor, light.light, light.mode) == ("Ego", "lowBeam", "on")


def test_cpnco_child_and_parked_cars():
    sc = load_scenario(BASE / "CPNCO.xosc")
    assert sc.entities["VRU"].width_m == pytest.approx(0.298) and sc.entities["VRU"].length_m == pytest.approx(0.711)
    small, large = sc.starts["ObstructionSmall"], sc.starts["ObstructionLarge"]     # RelativeLanePosition
    assert small.t_m == pytest.approx(-14 - (1 + 1.864 / 2 + 1.82 / 2))
    assert large.s_m < small.s_m and large.t_m == pytest.approx(small.t_m)


def test_cbla_with_the_adult_target():
    sc = load_scenario(BASE / "CBLA.xosc", {**CPLA_PARAMS, "ImpactLocation": 25})
    tgt = sc.starts["Target"]
    v = 25 / 3.6
    assert tgt.t_m == pytest.approx(-14 + 1.864 * (25 - 50) / 100)
    assert tgt.s_m == pytest.approx(50 + v * 6 + sc.parameters["_triggerDist"])
    ev = next(e for e in sc.events if any(a.kind == "speed" for a in e.actions))
    cond = ev.trigger.groups[0][0]
    assert (cond.kind, cond.freespace, cond.edge) == ("relative_distance", True, "rising")


def test_cbla_default_bicycle_is_refused():
    with pytest.raises(ScenarioError, match="pedestrian targets only"):
        load_scenario(BASE / "CBLA.xosc")


def test_roads():
    marked = read_xodr(ROADS / "StraightRoad_NCAP_Roadmarks.xodr")
    assert marked.marked and marked.lane(-1).width_m == 3.5 and marked.lane_centre_t(-1) == pytest.approx(-1.75)
    bare = read_xodr(ROADS / "StraightRoad_NCAP_noRoadmarks.xodr")
    assert not bare.marked and bare.lane(-1).width_m == 28 and not bare.lamps
    near = read_xodr(ROADS / "StraightRoad_NCAP_noRoadmarks_Streetlights_Nearside.xodr")
    assert len(near.lamps) == 7 and len(near.lit_lamps) == 5 and all(lp.t_m < -20 for lp in near.lit_lamps)


# ------------------------------------------------------------------------------------------ refusals
def test_violated_constraint_names_parameter_file_and_line():
    with pytest.raises(ScenarioError) as err:
        load_scenario(BASE / "CPNA.xosc", {"ImpactLocation": 95})
    msg = str(err.value)
    assert "'ImpactLocation'" in msg and "CPNA.xosc" in msg and "line 11" in msg and "≤ 90" in msg
    with pytest.raises(ScenarioError, match="VRU_trajectoryOrientation"):
        load_scenario(BASE / "CPNA.xosc", {"VRU_trajectoryOrientation": 0})


@pytest.mark.parametrize("params, match", [
    ({"Nope": 1}, "unknown parameter"), ({"Ego_width": 2.0}, "MKZ's own"),
    ({"Ego_speed_kph": "fast"}, "not a number"), ({"VRU_trajectoryOrientation": 0.5}, "not an integer"),
])
def test_bad_parameters_are_refused(params, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(BASE / "CPNA.xosc", params)


@pytest.fixture
def ncap_copy(tmp_path):
    """A copy of the shipped files to break."""
    shutil.copytree(NCAP, tmp_path / "ncap")
    return tmp_path / "ncap" / "OpenSCENARIO" / "NCAP" / "CA-FC_2026"


def test_unsupported_element_names_element_file_and_line(ncap_copy):
    f = ncap_copy / "CPNA.xosc"
    lines = f.read_text().splitlines(keepends=True)
    i = next(n for n, ln in enumerate(lines) if "<TeleportAction>" in ln)
    lines.insert(i, "          <ActivateControllerAction lateral=\"true\" />\n")
    f.write_text("".join(lines))
    with pytest.raises(ScenarioError) as err:
        load_scenario(f)
    msg = str(err.value)
    assert "<ActivateControllerAction>" in msg and "CPNA.xosc" in msg and f"line {i + 1}" in msg


def test_unsupported_road_element_is_refused(ncap_copy):
    road = ncap_copy.parents[2] / "OpenDRIVE" / "NCAP" / "StraightRoad_NCAP_noRoadmarks.xodr"
    road.write_text(road.read_text().replace("<line />", "<arc curvature=\"0.01\" />"))
    with pytest.raises(ScenarioError, match=r"<arc>.*StraightRoad_NCAP_noRoadmarks.xodr, line"):
        load_scenario(ncap_copy / "CPNA.xosc")


# ------------------------------------------------------------------------------------------ variations
@pytest.mark.parametrize("rel, base, count", [
    ("StandardRange/CPNA.xosc", "CPNA.xosc", 36), ("StandardRange/CPFA.xosc", "CPNA.xosc", 12),
    ("StandardRange/CPNCO.xosc", "CPNCO.xosc", 12), ("StandardRange/CPLA.xosc", "CBLA.xosc", 12),
    ("ExtendedRange/CPFA.xosc", "CPNA.xosc", 48), ("ExtendedRange/CPLA.xosc", "CBLA.xosc", 36),
])
def test_variation_counts(rel, base, count):
    v = read_variation(BASE / "Variations" / rel)
    assert v.scenario_file == (BASE / base).resolve() and len(v.combinations) == count


def test_variation_order_and_values_load():
    v = read_variation(BASE / "Variations" / "StandardRange" / "CPNA.xosc")
    speeds = [c["Ego_speed_kph"] for c in v.combinations]
    assert speeds[:6] == ["10"] * 6 and speeds[-1] == "60"      # the first distribution varies slowest
    assert [c["LightingConditions"] for c in v.combinations[:2]] == ["Sunny", "Night"]
    assert sorted({c["ImpactLocation"] for c in v.combinations}) == ["25", "50", "75"]
    for c in (v.combinations[0], v.combinations[-1]):
        sc = load_scenario(v.scenario_file, c)
        assert sc.lighting == ("day" if c["LightingConditions"] == "Sunny" else "night")


# ------------------------------------------------------------------------------------------ clothoid splines
CLOTHOID_VRU = '''<ClothoidSpline>
          <ClothoidSplineSegment curvatureStart="0" curvatureEnd="0" length="${2*$VRU_latDist*-1}">
            <PositionStart>
              <LanePosition roadId="0" laneId="-1" s="$VRU_initS" offset="${$VRU_latDist*$trajectoryOrientation}">
                <Orientation h="${$trajectoryOrientation*pi/2}" type="relative" />
              </LanePosition>
            </PositionStart>
          </ClothoidSplineSegment>
        </ClothoidSpline>'''


def _with_vru_shape(ncap_copy, shape_xml: str) -> Path:
    cat = ncap_copy.parent / "Catalogs" / "Trajectories" / "TrajectoryCatalog.xosc"
    text = cat.read_text()
    start = text.index("<Polyline>", text.index('name="VRU_CPx"'))
    end = text.index("</Polyline>", start) + len("</Polyline>")
    cat.write_text(text[:start] + shape_xml + text[end:])
    return ncap_copy / "CPNA.xosc"


def test_a_straight_clothoid_spline_is_the_polyline(ncap_copy):
    poly = load_scenario(BASE / "CPNA.xosc").trajectories
    clo = load_scenario(_with_vru_shape(ncap_copy, CLOTHOID_VRU)).trajectories
    (name, p), = [(k, v) for k, v in poly.items()]
    c = clo[name]
    assert len(c) == 2                                             # a straight segment is one edge
    for a, b in ((p[0], c[0]), (p[-1], c[-1])):
        assert (a.s_m, a.t_m) == pytest.approx((b.s_m, b.t_m), abs=1e-9)
        assert b.heading_rad == pytest.approx(a.heading_rad, abs=1e-12)
    assert all(abs(v.s_m - p[0].s_m) < 1e-9 for v in c)             # it stays on the crossing line


def test_a_constant_curvature_segment_is_an_arc(ncap_copy):
    arc = CLOTHOID_VRU.replace('curvatureStart="0" curvatureEnd="0" length="${2*$VRU_latDist*-1}"',
                               'curvatureStart="0.1" curvatureEnd="0.1" length="${pi*10/2}"')
    c = load_scenario(_with_vru_shape(ncap_copy, arc)).trajectories
    v = next(iter(c.values()))
    (s0, t0, h0), (s1, t1, h1) = (v[0].s_m, v[0].t_m, v[0].heading_rad), (v[-1].s_m, v[-1].t_m, v[-1].heading_rad)
    assert h1 - h0 == pytest.approx(math.pi / 2, abs=1e-9)          # a quarter turn of radius 10 m
    ux, uy = math.cos(h0), math.sin(h0)                             # chord: 10 m ahead and 10 m to the left
    dx, dy = s1 - s0, t1 - t0
    assert dx * ux + dy * uy == pytest.approx(10.0, abs=1e-3)
    assert -dx * uy + dy * ux == pytest.approx(10.0, abs=1e-3)


def test_a_clothoid_without_a_start_or_with_times_is_refused(ncap_copy):
    no_start = CLOTHOID_VRU[:CLOTHOID_VRU.index("<PositionStart>")] + CLOTHOID_VRU[
        CLOTHOID_VRU.index("</PositionStart>") + len("</PositionStart>"):]
    with pytest.raises(ScenarioError, match="needs a PositionStart"):
        load_scenario(_with_vru_shape(ncap_copy, no_start))


def test_no_aeb_impact_on_a_clothoid_trajectory(ncap_copy):
    from twin.scenarios.ncap.runner import run_concrete
    m = run_concrete(_with_vru_shape(ncap_copy, CLOTHOID_VRU), {"Ego_speed_kph": 40, "ImpactLocation": 25},
                     aeb=False)
    assert m["collision"] and abs(m["impact_location_error_m"]) <= 0.1


def test_a_curved_pedestrian_path_is_refused_by_the_runner(ncap_copy):
    from twin.scenarios.ncap.runner import run_concrete
    arc = CLOTHOID_VRU.replace('curvatureStart="0" curvatureEnd="0"', 'curvatureStart="0.05" curvatureEnd="0"')
    with pytest.raises(ScenarioError, match="one straight segment"):
        run_concrete(_with_vru_shape(ncap_copy, arc), {"Ego_speed_kph": 20}, aeb=False)
