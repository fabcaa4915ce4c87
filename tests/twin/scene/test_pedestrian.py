import math

import mujoco
import numpy as np
import pytest

from twin.scene.compose import SceneSpec
from twin.scene.pedestrian import CHILD, Motion, PedestrianSpec, joint_angles, segment_poses
from twin.sim import Twin, TwinConfig


@pytest.fixture(scope="module")
def ped_twin():
    peds = (PedestrianSpec(Motion(start=(10.0, 0.0))), PedestrianSpec(Motion(start=(12.0, 3.0)), kind="child"))
    return Twin(TwinConfig(scene=SceneSpec(pedestrians=peds)))


def _extent_z(tw: Twin, i: int) -> tuple[float, float]:
    z = tw.pedestrians.vertices(i, 0.0)[:, 2]
    return float(z.min()), float(z.max())


@pytest.mark.parametrize("i,height", [(0, 1.80), (1, CHILD.height_m)])
def test_standing_pedestrian_has_the_target_height_and_stands_on_the_ground(ped_twin, i, height):
    ped_twin.pedestrians.update(0.0)
    lo, hi = _extent_z(ped_twin, i)
    assert lo == pytest.approx(0.002, abs=0.01)  # on the road surface
    assert hi - lo == pytest.approx(height, abs=0.005)


def test_gait_swings_legs_and_arms_in_step_with_speed():
    walk = joint_angles(1.4, math.pi / 2)
    assert walk["hip"][0] > 0.3 and walk["hip"][1] < -0.3
    assert walk["shoulder"][0] < 0 < walk["shoulder"][1], "arms swing against the legs"
    stand = joint_angles(0.0, math.pi / 2)
    assert stand["hip"] == (0.0, 0.0) and stand["knee"] == (0.0, 0.0)
    pos_a, _ = segment_poses(CHILD, Motion(start=(0, 0), end=(10, 0), speed_mps=1.4).state_at(1.0, CHILD.height_m))
    pos_b, _ = segment_poses(CHILD, Motion(start=(0, 0), end=(10, 0), speed_mps=1.4).state_at(1.3, CHILD.height_m))
    assert not np.allclose(pos_a[5:] - pos_a[0], pos_b[5:] - pos_b[0])


def test_motion_keeps_its_speed_once_at_speed():
    m = Motion(start=(0.0, 0.0), end=(0.0, 30.0), speed_mps=1.39, start_time_s=0.5, accel_distance_m=1.0)
    assert m.distance_at(0.4) == (0.0, 0.0)
    t_acc = 0.5 + 2 * 1.0 / 1.39
    d1, v1 = m.distance_at(t_acc + 1.0)
    d2, v2 = m.distance_at(t_acc + 3.0)
    assert v1 == v2 == pytest.approx(1.39)
    assert d2 - d1 == pytest.approx(2 * 1.39)
    assert m.distance_at(100.0) == (30.0, 0.0)


@pytest.mark.parametrize("kwargs,match", [({"kind": "robot"}, "kind"), ({"height_scale": 2.0}, "height_scale")])
def test_bad_pedestrian_specs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PedestrianSpec(Motion(start=(0, 0)), **kwargs)
    with pytest.raises(ValueError, match="speed_mps"):
        Motion(start=(0, 0), end=(1, 0), speed_mps=-1.0)
