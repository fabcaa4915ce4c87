"""Street dressing (twin.scene.street), sky, road texture, car props and the sun's variation."""
import math

import mujoco
import numpy as np
import pytest

from twin.scene.compose import SceneSpec, build_arena, build_scene
from twin.scene.lighting import SUN_ELEVATION_RANGE_RAD, lighting_variant, sun_angles, sun_direction
from twin.scene.props import PROP_SIZES, PropSpec
from twin.scene.road import (DASH_OFF_M, DASH_ON_M, LINE_WIDTH_M, ROAD_TEXTURE_PERIODS, RoadSpec, _road_texture)
from twin.scene.street import (MAX_STREET_LIGHTS, OVERHEAD_CLEARANCE_M, ROAD_CLEARANCE_M, STREET_PREFIX, StreetSpec,
                               aim_street_lights, lit_lamps, street_layout)

ROADS = {
    "straight": RoadSpec(length_m=150.0, seed=3),
    "left_curve": RoadSpec(kind="curved", radius_m=150.0, lead_in_m=40.0, length_m=220.0, seed=4),
    "right_curve": RoadSpec(kind="curved", radius_m=-60.0, lead_in_m=30.0, length_m=200.0, seed=5),
}


def _compile(root) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())


def _street_vertices_world(model: mujoco.MjModel) -> np.ndarray:
    """World positions of every vertex of every ``street_`` mesh geom."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    out = []
    for g in range(model.ngeom):
        if not model.geom(g).name.startswith(STREET_PREFIX) or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        m = model.geom_dataid[g]
        v = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
        out.append(data.geom_xpos[g] + v @ data.geom_xmat[g].reshape(3, 3).T)
    return np.concatenate(out)


def _band_offsets(road: RoadSpec, xy: np.ndarray) -> np.ndarray:
    """(s, lateral) of world points, the nearer road part winning (RoadSpec.to_road)."""
    return np.array([road.to_road(float(x), float(y)) for x, y in xy])


def _beyond(road: RoadSpec, sl: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Points off the road's length, or at least ROAD_CLEARANCE_M outside the lateral band [lo, hi]."""
    s, lat = sl[:, 0], sl[:, 1]
    off_length = (s < -1e-6) | (s > road.length_m + 1e-6)
    return off_length | (lat <= lo - ROAD_CLEARANCE_M + 1e-4) | (lat >= hi + ROAD_CLEARANCE_M - 1e-4)


@pytest.mark.parametrize("name", sorted(ROADS))
def test_dressing_stays_off_the_road_parking_strip_and_sidewalks(name):
    road = ROADS[name]
    e = road.edges
    back_r, back_l = e["right_kerb"] - road.sidewalk_width_m, e["left_kerb"] + road.sidewalk_width_m
    model = _compile(build_arena(SceneSpec(road=road)))
    v = _street_vertices_world(model)
    assert len(v) > 1000, "the street is dressed"
    low = v[:, 2] < OVERHEAD_CLEARANCE_M
    sl_low = _band_offsets(road, v[low, :2])
    assert _beyond(road, sl_low, back_r, back_l).all(), "low parts stand beyond the sidewalks"
    sl_high = _band_offsets(road, v[~low, :2])
    assert _beyond(road, sl_high, e["right_kerb"], e["left_kerb"]).all(), "nothing hangs over the road"
    # footprints, densely sampled (mesh vertices alone could straddle a strip)
    layout = street_layout(road, StreetSpec())
    for it in layout.items:
        sl = _band_offsets(road, it.samples(0.25, 0.5))
        assert _beyond(road, sl, back_r, back_l).all(), it
    kinds = {it.kind for it in layout.items}
    assert {"block", "lamp", "tree"} <= kinds and kinds & {"bench", "bin", "bollard", "hydrant", "shelter"}
    # both sides are dressed, with varied set-backs
    for side in ("right", "left"):
        offs = [abs(road.to_road(*it.centre_xy)[1]) for it in layout.items if it.side == side and it.kind == "block"]
        assert len(offs) >= 2 and np.ptp(offs) > 0.5


def test_street_geoms_are_visual_only_in_the_road_group_and_snake_case():
    model = _compile(build_arena(SceneSpec(road=ROADS["straight"], lighting="night")))
    names = [model.geom(g).name for g in range(model.ngeom) if model.geom(g).name.startswith(STREET_PREFIX)]
    assert {"street_buildings", "street_trees", "street_furniture", "street_lamp_glow"} <= set(names)
    for n in names:
        g = model.geom(n)
        assert g.contype == 0 and g.conaffinity == 0 and g.group == 1 and n == n.lower() and " " not in n
    assert model.ngeom < 20, "the dressing is a few merged meshes, not hundreds of geoms"


def test_layout_is_deterministic_from_the_seed():
    road = ROADS["left_curve"]
    a = street_layout(road, StreetSpec(seed=7))
    street_layout.cache_clear()
    b = street_layout(road, StreetSpec(seed=7))
    c = street_layout(road, StreetSpec(seed=8))
    key = [(it.kind, it.centre_xy, it.half_m, it.height_m) for it in a.items]
    assert key == [(it.kind, it.centre_xy, it.half_m, it.height_m) for it in b.items]
    assert key != [(it.kind, it.centre_xy, it.half_m, it.height_m) for it in c.items]
    assert street_layout(road, StreetSpec()) == street_layout(road, StreetSpec(seed=road.seed)), "default: road seed"
    m1, m2 = (_compile(build_arena(SceneSpec(road=road, street=StreetSpec(seed=7)))) for _ in range(2))
    assert np.array_equal(m1.mesh_vert, m2.mesh_vert) and np.array_equal(m1.tex_data, m2.tex_data)


def test_disabled_street_adds_nothing_and_density_scales():
    road = ROADS["straight"]
    model = _compile(build_arena(SceneSpec(road=road, street=StreetSpec(enabled=False))))
    assert not [n for n in (model.geom(g).name for g in range(model.ngeom)) if n.startswith(STREET_PREFIX)]
    assert model.nlight == 1
    sparse = street_layout(road, StreetSpec(density=0.3))
    dense = street_layout(road, StreetSpec(density=1.5))
    assert len(sparse.items) < len(dense.items)
    assert [it.kind for it in street_layout(road, StreetSpec(density=0.0)).items] == ["lamp"] * len(sparse.lamps)


@pytest.mark.parametrize("kwargs,field", [
    ({"density": 3.0}, "density"), ({"density": float("nan")}, "density"),
    ({"building_setback_m": (5.0, 2.0)}, "building_setback_m"),
    ({"building_setback_m": (0.1, 5.0)}, "building_setback_m"),
    ({"tree_setback_m": (0.0, 1.0)}, "tree_setback_m"), ({"furniture_setback_m": (1.0,)}, "furniture_setback_m"),
    ({"lamp_spacing_m": 2.0}, "lamp_spacing_m"), ({"lamp_sides": "top"}, "lamp_sides"),
    ({"lamp_height_m": 30.0}, "lamp_height_m"), ({"max_street_lights": 5}, "max_street_lights"),
    ({"max_street_lights": 1.5}, "max_street_lights"), ({"seed": -1}, "seed"), ({"enabled": "yes"}, "enabled")])
def test_bad_street_values_name_the_field_and_range(kwargs, field):
    with pytest.raises(ValueError, match=rf"street {field}=.*allowed"):
        StreetSpec(**kwargs)


def _active_lights(model: mujoco.MjModel) -> int:
    return int(model.light_active.sum()) + int(model.vis.headlight.active != 0)   # 2 = "auto", on here


@pytest.mark.parametrize("lighting", ["day", "dusk", "night"])
def test_street_lights_at_dusk_and_night_within_the_light_budget(lighting):
    road = RoadSpec(length_m=200.0, seed=2)
    model = _compile(build_scene(SceneSpec(road=road, lighting=lighting)))
    street = [model.light(f"street_light_{k}") for k in range(MAX_STREET_LIGHTS)]
    on = sum(int(model.light_active[lt.id]) for lt in street)
    assert on == (0 if lighting == "day" else MAX_STREET_LIGHTS)
    assert _active_lights(model) <= 8, "OpenGL fixed function draws at most 8 lights (headlight included)"
    glow = model.material("street_lamp_glow")
    assert (glow.emission[0] > 0) == (lighting != "day")
    if lighting != "day":
        # spot lights hang under lamp heads ahead of the car (home pose at x = 0), pointing down
        car_s = road.to_road(0.0, 0.0)[0]
        lamps = lit_lamps(street_layout(road, StreetSpec()), car_s, MAX_STREET_LIGHTS)
        for lt, lamp in zip(street, lamps):
            assert model.light_pos[lt.id] == pytest.approx(lamp.light_pos)
            assert 5.0 <= lamp.s_m - car_s <= 80.0 and model.light_dir[lt.id][2] < -0.9


def test_aim_street_lights_follows_the_car():
    road = RoadSpec(length_m=300.0, seed=2)
    model = _compile(build_scene(SceneSpec(road=road, lighting="night")))
    layout = street_layout(road, StreetSpec())
    assert aim_street_lights(model, layout, 150.0) == MAX_STREET_LIGHTS
    xs = sorted(model.light_pos[model.light(f"street_light_{k}").id][0] for k in range(MAX_STREET_LIGHTS))
    assert xs[0] >= road.point(155.0, 0.0)[0] - 1e-6
    assert aim_street_lights(model, layout, 150.0, lights_on=False) == 0
    assert _active_lights(model) <= 8


def test_cars_have_body_glass_wheels_and_trim_inside_their_footprint():
    props = (PropSpec("small_car", 10.0, -3.2, rgb=(0.8, 0.1, 0.1)), PropSpec("large_car", 20.0, -3.2))
    model = _compile(build_scene(SceneSpec(road=ROADS["straight"], props=props)))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for i, prop in enumerate(props):
        body = model.body(f"prop_{i}")
        assert body.mocapid[0] >= 0
        names = [model.geom(g).name for g in range(model.ngeom) if model.geom_bodyid[g] == body.id]
        assert set(names) == {f"prop_{i}_{p}" for p in ("body", "glass", "wheels", "trim")}
        assert model.geom(f"prop_{i}_body").rgba[:3] == pytest.approx(prop.rgb)
        assert model.material(model.geom(f"prop_{i}_glass").matid[0]).specular[0] > 0.5, "reflective glass"
        length, width, height = PROP_SIZES[prop.kind]
        for part in ("body", "glass", "wheels", "trim"):
            g = model.geom(f"prop_{i}_{part}")
            m = model.geom_dataid[g.id]
            v = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
            local = model.geom_pos[g.id] + v @ _quat_mat(model.geom_quat[g.id]).T
            assert np.all(np.abs(local[:, 0]) <= 0.5 * length + 1e-3)
            assert np.all(np.abs(local[:, 1]) <= 0.5 * width + 1e-3)
            assert np.all((local[:, 2] >= -1e-3) & (local[:, 2] <= height + 1e-3))
        assert model.geom_contype[model.geom(f"prop_{i}_body").id] == 0


def _quat_mat(q) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, float))
    return m.reshape(3, 3)


def test_sun_direction_variants_and_override():
    a = lighting_variant("day", np.random.default_rng(3))
    b = lighting_variant("day", np.random.default_rng(3))
    assert a == b
    for name in ("day", "dusk"):
        for seed in range(20):
            az, el = sun_angles(lighting_variant(name, np.random.default_rng(seed)).sun_dir)
            lo, hi = SUN_ELEVATION_RANGE_RAD[name]
            assert lo - 1e-9 <= el <= hi + 1e-9
    rng = np.random.default_rng(0)
    assert lighting_variant("night", rng).sun_dir == (0.0, 0.0, -1.0) and rng.random() == pytest.approx(
        np.random.default_rng(0).random(3)[2]), "night still draws two numbers"
    d = sun_direction(0.5, math.radians(30))
    assert sun_angles(d) == pytest.approx((0.5, math.radians(30)))
    model = _compile(build_arena(SceneSpec(road=ROADS["straight"], sun_dir=d, street=StreetSpec(enabled=False))))
    assert model.light_dir[model.light("sun").id] == pytest.approx(d, abs=1e-6)
    with pytest.raises(ValueError, match="sun_dir"):
        SceneSpec(sun_dir=(0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="elevation_rad"):
        sun_direction(0.0, -0.1)


def test_road_texture_keeps_the_markings_and_its_seed():
    road = RoadSpec(seed=11)
    tex, width_m = _road_texture(road)
    again, _ = _road_texture(RoadSpec(seed=11))
    assert np.array_equal(tex, again) and not np.array_equal(tex, _road_texture(RoadSpec(seed=12))[0])
    px = 24.0
    e = road.edges
    period_px = int(round((DASH_ON_M + DASH_OFF_M) * px))
    assert tex.shape[1] == period_px * ROAD_TEXTURE_PERIODS
    grey = tex.mean(axis=2)

    def row(lat):
        return int(round((e["left_kerb"] - lat) * px))

    for line in ("right_edge_line", "left_edge_line"):
        assert grey[row(e[line])].min() > 200, line
    dash_px = int(round(DASH_ON_M * px))
    for k in range(ROAD_TEXTURE_PERIODS):
        on = grey[row(e["centre_line"]), k * period_px + 2:k * period_px + dash_px - 2]
        off = grey[row(e["centre_line"]), k * period_px + dash_px + 2:(k + 1) * period_px - 2]
        assert on.min() > 200 and off.max() < 140
    # the asphalt beside a line is plain; elsewhere it is worn (patches, cracks: more variation)
    beside = grey[row(e["right_edge_line"]) + int(0.3 * px)]
    assert grey[row(0.0) - 20:row(0.0) + 20].std() > beside.std()
    assert int(round(LINE_WIDTH_M * px)) >= 3


@pytest.mark.slow
def test_skybox_face_directions_match_the_renderer():
    """The painted sky relies on MuJoCo's skybox face convention: render a skybox whose colour encodes
    each texel's direction and compare with the camera rays."""
    import cv2
    from dm_control import mjcf
    from twin.scene.sky import SKY_LAYOUT, _face_dirs
    n = 64
    img = np.zeros((3 * n, 4 * n, 3), np.uint8)
    for k, face in enumerate(SKY_LAYOUT):
        if face != ".":
            r, c = divmod(k, 4)
            img[r * n:(r + 1) * n, c * n:(c + 1) * n] = np.round(127.5 * (1.0 + _face_dirs(face, n)))
    root = mjcf.RootElement()
    ok, png = cv2.imencode(".png", img[:, :, ::-1])
    root.asset.add("texture", name="sky", type="skybox", file=mjcf.Asset(png.tobytes(), ".png"), gridsize=[3, 4],
                   gridlayout=SKY_LAYOUT)
    root.visual.headlight.ambient = [1, 1, 1]
    root.visual.headlight.diffuse = [0, 0, 0]
    root.worldbody.add("camera", name="c", pos=[0, 0, 0], fovy=30)
    model = _compile(root)
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, 32, 32)
    rng = np.random.default_rng(1)
    try:
        for _ in range(8):
            f = rng.normal(size=3)
            f /= np.linalg.norm(f)
            up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            x = np.cross(f, up)
            x /= np.linalg.norm(x)
            q = np.zeros(4)
            mujoco.mju_mat2Quat(q, np.stack([x, np.cross(x, f), -f], axis=1).ravel())
            model.cam_quat[0] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="c")
            d = renderer.render()[16, 16].astype(float) / 127.5 - 1.0
            assert math.degrees(math.acos(np.clip(d @ f / np.linalg.norm(d), -1, 1))) < 3.0
    finally:
        renderer.close()


@pytest.mark.slow
def test_street_lights_light_the_road_at_night():
    """A night frame is brighter on the road ahead with the street lights than without them."""
    from twin.sensors.camera import Camera
    from twin.sim import Twin, TwinConfig
    road = RoadSpec(length_m=150.0, seed=2)
    means = []
    for n in (0, MAX_STREET_LIGHTS):
        tw = Twin(TwinConfig(scene=SceneSpec(road=road, lighting="night", street=StreetSpec(max_street_lights=n))))
        tw.reset()
        cam = Camera(tw.model, tw.data, 320, 180)
        try:
            rgb = cam.render_rgb()
        finally:
            cam.close()
        means.append(float(rgb[95:140, 60:260].mean()))
    assert means[1] > means[0] + 3.0, means


def test_lamps_at_given_road_positions():
    from twin.scene.road import RoadSpec
    from twin.scene.street import StreetSpec, street_layout
    road = RoadSpec(length_m=200.0)
    lay = street_layout(road, StreetSpec(density=0.0, lamp_sides="right", lamp_s_m=(52.7, 77.7, 102.7, 250.0),
                                         lamp_height_m=5.0))
    assert [round(lp.s_m, 3) for lp in lay.lamps] == [52.7, 77.7, 102.7]     # beyond the road's end: dropped
    assert {lp.side for lp in lay.lamps} == {"right"} and all(lp.head_xyz[2] == 5.0 for lp in lay.lamps)
    with pytest.raises(ValueError, match="lamp_s_m"):
        StreetSpec(lamp_s_m=(float("nan"),))
