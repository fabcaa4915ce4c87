"""Skinned human pedestrians: baked bodies, skinning, clothes, and labels that are exact for the mesh."""
import math

import mujoco
import numpy as np
import pytest

from twin.scene.compose import SceneSpec
from twin.scene.human_model import library
from twin.scene.human_texture import paint
from twin.scene.pedestrian import (ADULT, CHILD, Appearance, Motion, PedestrianSpec, random_appearance,
                                   segment_poses, stride_length_m)
from twin.scene.props import PropSpec
from twin.sensors.camera import Camera
from twin.sensors.ground_truth import pedestrian_labels
from twin.sim import Twin, TwinConfig


def test_bodies_cover_both_kinds_sexes_and_builds_at_the_iso_heights():
    lib = library()
    adults, children = lib.of_kind("adult"), lib.of_kind("child")
    assert len(adults) >= 6 and len(children) >= 3
    assert {b.name.split("_")[0] for b in adults} == {"man", "woman"}
    for b in adults + children:
        target = ADULT if b.kind == "adult" else CHILD
        assert b.height_m == pytest.approx(target.height_m)
        assert np.all(np.isfinite(b.vertices)) and b.vertices.shape == adults[0].vertices.shape
    # builds differ: the heavy man is wider at the waist than the slim one
    def waist_width(b):
        z = b.skeleton.hip_centre[2] + 0.1 * b.height_m
        band = np.abs(b.vertices[:, 2] - z) < 0.01
        torso = band & (np.abs(b.vertices[:, 1]) < 0.2)
        return np.ptp(b.vertices[torso, 1])
    assert waist_width(lib.body("man_heavy")) > 1.1 * waist_width(lib.body("man_slim"))
    assert np.allclose(lib.weights.sum(axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("name", ["man_average", "woman_slim", "girl"])
def test_rest_pose_skinning_reproduces_the_mesh(name):
    """Segments at their bind poses must leave every vertex where it was modelled."""
    b = library().body(name)
    v = b.skin(b.bind_pos, b.bind_quat)
    assert np.abs(v - b.vertices).max() < 1e-6  # float32 weights


def test_standing_pose_stands_on_the_ground_at_the_body_height():
    b = library().body("woman_heavy")
    pos, quat = segment_poses(ADULT, Motion(start=(3.0, 4.0)).state_at(0.0, 1.8), skeleton=b.skeleton)
    v = b.skin(pos, quat)
    assert v[:, 2].min() == pytest.approx(0.0, abs=2e-3)
    assert np.ptp(v[:, 2]) == pytest.approx(1.80, abs=2e-3)
    assert np.hypot(v[:, 0].mean() - 3.0, v[:, 1].mean() - 4.0) < 0.1


def test_clothes_are_painted_deterministically_and_differ_between_outfits():
    b = library().body("man_average")
    rng = np.random.default_rng(5)
    a1, a2 = random_appearance(rng), random_appearance(rng)
    t1 = paint(b, a1)
    assert t1.shape == (512, 512, 3) and t1.dtype == np.uint8
    assert np.array_equal(t1, paint(b, a1))
    assert np.abs(t1.astype(int) - paint(b, a2)).mean() > 10
    # a skirt on a female body shows bare legs below the knee; trousers cover them
    w = library().body("woman_average")
    skirt = paint(w, Appearance(bottom="skirt", trousers=(0.9, 0.1, 0.1), grain=0.0))
    trousers = paint(w, Appearance(bottom="trousers", trousers=(0.9, 0.1, 0.1), grain=0.0))
    red = lambda t: np.mean((t[..., 0] > 150) & (t[..., 1] < 80))  # noqa: E731
    assert red(trousers) > red(skirt) > 0.0


def test_bad_appearance_names_the_field():
    with pytest.raises(ValueError, match="bottom='kilt'"):
        Appearance(bottom="kilt")
    with pytest.raises(ValueError, match="body_pick"):
        Appearance(body_pick=1.5)
    with pytest.raises(ValueError, match="body='robot'"):
        Appearance(body="robot").body_for("adult")


def test_pedestrians_take_no_part_in_the_dynamics():
    tw = Twin(TwinConfig(scene=SceneSpec(pedestrians=(PedestrianSpec(Motion(start=(8.0, 0.0))),))))
    m = tw.model
    for s in ("torso", "thigh_left", "shin_right"):
        body = m.body(f"pedestrian_0_{s}")
        assert body.mocapid[0] >= 0
    owned = np.flatnonzero(tw.pedestrians.geom_owner[:m.ngeom] >= 0)
    assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in owned)
    assert m.nskin == 1 and m.skin_bonenum[0] == 9


# --------------------------------------------------------------------------- rendered (slow)
@pytest.fixture(scope="module")
def street():
    peds = (PedestrianSpec(Motion(start=(12.0, -1.4), heading_rad=math.pi), appearance=random_appearance(
        np.random.default_rng(2))),)
    props = (PropSpec("small_car", x_m=9.0, y_m=-3.2),)
    tw = Twin(TwinConfig(scene=SceneSpec(pedestrians=peds, props=props)))
    tw.reset()
    cam = Camera(tw.model, tw.data, 640, 360, tw.pedestrians.geom_owner)
    yield tw, cam
    cam.close()


def _place(tw, cam, forward_m, lateral_m, heading_rad=math.pi):
    pos, _ = cam.pose_world()
    tw.pedestrians.set_motion(0, Motion(start=(float(pos[0] + forward_m), float(pos[1] + lateral_m)),
                                        heading_rad=heading_rad))
    tw.pedestrians.update(0.0)


def _changed_box(tw, cam):
    """Box of the pixels that change when the pedestrian is taken away (independent of segmentation)."""
    with_ped = cam.render_rgb().astype(int)
    tw.pedestrians.visible[0] = False
    tw.pedestrians.update(0.0)
    without = cam.render_rgb().astype(int)
    tw.pedestrians.visible[0] = True
    tw.pedestrians.update(0.0)
    ys, xs = np.nonzero(np.abs(with_ped - without).sum(axis=2) > 0)
    return [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], len(xs)


@pytest.mark.slow
@pytest.mark.parametrize("occluded", [False, True])
def test_visible_box_is_exactly_the_pixels_the_mesh_covers(street, occluded):
    """The segmentation's visible box equals the box of the pixels the pedestrian changes, also when a
    parked car hides part of it."""
    tw, cam = street
    pos, _ = cam.pose_world()
    if occluded:  # a car 8 m ahead hides the lower body of a pedestrian 13 m ahead
        tw.props.place(0, float(pos[0] + 8.0), float(pos[1] - 1.0), 0.0)
    else:
        tw.props.hide(0)
    _place(tw, cam, 13.0, -0.5)
    lab = pedestrian_labels(cam, tw.pedestrians, 0.0)[0]
    box, n_changed = _changed_box(tw, cam)
    assert lab["bbox_visible"] == pytest.approx(box, abs=1.0)
    assert lab["visible_pixels"] == pytest.approx(n_changed, rel=0.03)
    if occluded:
        assert 0.3 < lab["occlusion"] < 0.95
        assert lab["bbox_full"][3] > lab["bbox_visible"][3] + 10  # the car hides the legs
        assert lab["bbox_full"][1] == lab["bbox_visible"][1]
    else:
        assert lab["occlusion"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.slow
def test_walking_gait_makes_the_side_view_box_width_oscillate_at_the_step_frequency(street):
    tw, cam = street
    tw.props.hide(0)
    pos, _ = cam.pose_world()
    speed = 1.4
    start = (float(pos[0] + 10.0), float(pos[1] - 3.0))
    tw.pedestrians.set_motion(0, Motion(start=start, end=(start[0], start[1] + 20.0), speed_mps=speed,
                                        accel_distance_m=0.0))
    fps, n = 30.0, 90
    widths = []
    for k in range(n):
        t = k / fps
        tw.pedestrians.update(t)
        seg = cam.render_segmentation()
        own = tw.pedestrians.geom_owner[np.maximum(seg, 0)]
        xs = np.nonzero((own == 0) & (seg >= 0))[1]
        widths.append(xs.max() - xs.min() + 1)
    w = np.asarray(widths, float)
    assert np.ptp(w) > 8, "legs and arms swing: the side view's width changes"
    k = np.arange(n)
    detrended = w - np.polyval(np.polyfit(k, w, 2), k)  # perspective changes slowly as it walks
    spec = np.abs(np.fft.rfft(detrended * np.hanning(n)))
    freqs = np.fft.rfftfreq(n, 1.0 / fps)
    step_hz = 2.0 * speed / stride_length_m(1.80, speed)
    assert freqs[1:][np.argmax(spec[1:])] == pytest.approx(step_hz, rel=0.2)
    # standing still: the width does not change
    tw.pedestrians.set_motion(0, Motion(start=start, heading_rad=math.pi / 2))
    still = []
    for k in range(3):
        tw.pedestrians.update(k / fps)
        seg = cam.render_segmentation()
        xs = np.nonzero((tw.pedestrians.geom_owner[np.maximum(seg, 0)] == 0) & (seg >= 0))[1]
        still.append(xs.max() - xs.min())
    assert np.ptp(still) == 0


@pytest.mark.slow
def test_same_seed_same_pixels_in_a_fresh_scene():
    def render():
        rng = np.random.default_rng(11)
        peds = tuple(PedestrianSpec(Motion(start=(9.0 + 3 * k, -1.4 + k)), appearance=random_appearance(rng),
                                    kind=("adult", "child")[k % 2]) for k in range(2))
        tw = Twin(TwinConfig(scene=SceneSpec(pedestrians=peds)))
        tw.reset()
        cam = Camera(tw.model, tw.data, 320, 180, tw.pedestrians.geom_owner)
        tw.pedestrians.update(0.5)
        img = cam.render_rgb().copy()
        cam.close()
        return img
    a, b = render(), render()
    assert np.array_equal(a, b)


@pytest.mark.slow
def test_redressing_a_pedestrian_changes_its_shape_and_clothes_without_a_rebuild(street):
    tw, cam = street
    _place(tw, cam, 7.0, 0.0)
    before = cam.render_rgb().copy()
    lab0 = pedestrian_labels(cam, tw.pedestrians, 0.0, full_silhouettes=False)[0]
    tex = tw.pedestrians.set_appearance(0, Appearance(body="man_heavy", shirt=(0.9, 0.1, 0.1)))
    cam.upload_texture(tex)
    tw.pedestrians.update(0.0)
    after = cam.render_rgb()
    lab1 = pedestrian_labels(cam, tw.pedestrians, 0.0, full_silhouettes=False)[0]
    assert np.abs(after.astype(int) - before).sum() > 1000
    b0, b1 = lab0["bbox_visible"], lab1["bbox_visible"]
    assert (b1[2] - b1[0]) > (b0[2] - b0[0]) - 2  # the heavy body is at least as wide
    assert lab1["dimensions_hwl_m"][0] == pytest.approx(1.80, abs=1e-3)
    mujoco.mj_kinematics(tw.model, tw.data)
