"""The MJCF model: it loads, steps cleanly, and matches its model card."""
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.scene.compose import CAR_PREFIX, MKZ_XML, PedestrianPlacement, SceneSpec, build_scene
from twin.vehicle.spec import LENGTH_M, WIDTH_M

MJCF_DIR = MKZ_XML.parent


def _step_clean(model: mujoco.MjModel, seconds: float = 1.0) -> mujoco.MjData:
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert [w.number for w in data.warning] == [0] * len(data.warning), "MuJoCo warnings while stepping"
    assert np.all(np.isfinite(data.qpos))
    return data


@pytest.mark.parametrize("path", sorted(MJCF_DIR.glob("*.xml")), ids=lambda p: p.name)
def test_every_mjcf_file_loads_and_steps(path: Path):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = _step_clean(model)
    if "scene" in path.name:
        chassis = model.body("chassis").id
        assert 0.25 < data.xpos[chassis][2] < 0.40, "car should rest on its wheels"


def test_composed_scene_loads_and_steps():
    root = build_scene(SceneSpec(pedestrians=(PedestrianPlacement(20.0, -1.4),)))
    from dm_control import mjcf
    physics = mjcf.Physics.from_mjcf_model(root)
    _step_clean(physics.model.ptr)


def test_model_card_numbers():
    m = mujoco.MjModel.from_xml_path(str(MKZ_XML))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    chassis = m.body("chassis").id
    assert m.body_subtreemass[chassis] == pytest.approx(1725.0)
    hubs = {w: d.site_xpos[m.site(f"hub_{w}").id] for w in ("fl", "fr", "rl", "rr")}
    assert hubs["fl"][0] - hubs["rl"][0] == pytest.approx(2.8498)
    assert hubs["fl"][1] - hubs["fr"][1] == pytest.approx(1.5824)
    assert m.geom("tire_fl").size[0] == pytest.approx(0.33)
    com = d.subtree_com[chassis]
    front_share = (com[0] - hubs["rl"][0]) / 2.8498
    assert front_share == pytest.approx(0.57, abs=1e-3)
    assert com[2] == pytest.approx(0.55, abs=1e-3)
    lo = d.site_xpos[m.site("rear_bumper").id][0]
    hi = d.site_xpos[m.site("front_bumper").id][0]
    assert hi - lo == pytest.approx(LENGTH_M, abs=1e-3)
    assert 2 * m.geom("body_lower").size[1] == pytest.approx(WIDTH_M, abs=1e-3)
    # steering: road-wheel limit ±0.6 rad on both front joints, rear wheels do not steer
    for w in ("fl", "fr"):
        assert np.allclose(m.joint(f"steer_{w}").range, [-0.6, 0.6])
    assert "steer_rl" not in [m.joint(i).name for i in range(m.njnt)]
    # the sensor mount sits beyond the passenger (right) side of the body
    mount = d.site_xpos[m.site("sensor_mount").id]
    assert mount[1] < -0.5 * WIDTH_M


def test_whole_car_yaw_inertia_about_its_com():
    m = mujoco.MjModel.from_xml_path(str(MKZ_XML))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    com = d.subtree_com[m.body("chassis").id]
    izz = 0.0
    for b in range(1, m.nbody):
        r = d.xipos[b] - com
        rot = d.ximat[b].reshape(3, 3)
        inertia_world = rot @ np.diag(m.body_inertia[b]) @ rot.T
        izz += inertia_world[2, 2] + m.body_mass[b] * (r[0] ** 2 + r[1] ** 2)
    assert izz == pytest.approx(3000.0, rel=0.01)


def test_braking_pitches_nose_down_and_loads_the_front(paper_twin):
    from controllers.dbw import CmdType, DbwCommand, PedalCommand
    tw = paper_twin
    front, rear = (tw.model.site(f"{CAR_PREFIX}{end}_bumper").id for end in ("front", "rear"))

    def bumper_heights():
        xyz = tw.data.site_xpos
        return xyz[front, 2], xyz[rear, 2], float(np.linalg.norm(xyz[front, :2] - xyz[rear, :2]))

    tw.reset(speed_mps=15.0)
    tw.step(50)
    static_front = tw.diag[:2, 2].sum()
    zf0, zr0, _ = bumper_heights()
    pitch0 = tw.pitch_rad
    tw.command(DbwCommand(brake=PedalCommand(CmdType.TORQUE, 3000.0)))
    tw.step(400)
    assert tw.pitch_rad > 0.005
    assert tw.diag[:2, 2].sum() > static_front + 1000.0
    # the body seen independently: the front bumper dives, the rear one rises, by the reported pitch
    zf1, zr1, span = bumper_heights()
    assert zf1 < zf0 - 0.01 and zr1 > zr0 + 0.01
    assert ((zr1 - zf1) - (zr0 - zf0)) / span == pytest.approx(math.sin(tw.pitch_rad) - math.sin(pitch0), rel=0.01)
