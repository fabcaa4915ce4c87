"""Rendering through EGL, camera geometry against the renders, ground truth and datasets (slow)."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from twin.cli import main
from twin.scene.compose import SceneSpec
from twin.scene.pedestrian import Motion, PedestrianSpec
from twin.sensors.camera import Camera
from twin.sensors.ground_truth import pedestrian_labels
from twin.sim import Twin, TwinConfig

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def rig():
    peds = (PedestrianSpec(Motion(start=(10.0, -1.4), heading_rad=math.pi)),)
    tw = Twin(TwinConfig(scene=SceneSpec(pedestrians=peds)))
    tw.reset()
    cam = Camera(tw.model, tw.data, 640, 360, tw.pedestrians.geom_owner)
    yield tw, cam
    cam.close()


def _stand_at(tw, cam, depth_m, heading_rad=math.pi / 2):
    """Stand the pedestrian ``depth_m`` in front of the camera, on its optical axis' ground track, facing
    across the road (feet pointing sideways, so the whole figure sits at one depth)."""
    pos, _ = cam.pose_world()
    tw.pedestrians.set_motion(0, Motion(start=(float(pos[0] + depth_m), float(pos[1])), heading_rad=heading_rad))
    tw.pedestrians.update(0.0)
    return pedestrian_labels(cam, tw.pedestrians, 0.0)[0]


def test_pedestrian_projects_to_the_expected_pixel(rig):
    tw, cam = rig
    lab = _stand_at(tw, cam, 10.0, heading_rad=math.pi)  # facing the camera: left-right symmetric
    model = cam.model_in_car()
    centre = np.array(lab["center_cam_m"])
    u_expected = model.project(centre)[0][0]
    box = lab["bbox_visible"]
    assert 0.5 * (box[0] + box[2]) == pytest.approx(u_expected, abs=1.0)
    top = centre - np.array([0.0, 0.5 * lab["dimensions_hwl_m"][0], 0.0])  # head top, camera y is down
    assert box[1] == pytest.approx(model.project(top)[0][1], abs=1.0)


@pytest.mark.parametrize("depth", [5.0, 10.0, 20.0])
def test_box_height_is_f_h_over_z(rig, depth):
    tw, cam = rig
    lab = _stand_at(tw, cam, depth)
    box = lab["bbox_visible"]
    f = cam.model_in_car().fy_px
    assert box[3] - box[1] == pytest.approx(f * 1.80 / lab["depth_m"], rel=0.03)
    assert lab["truncation"] == 0.0 and lab["occlusion"] == pytest.approx(0.0, abs=1e-9)
    assert lab["distance_m"] == pytest.approx(math.hypot(lab["depth_m"], *lab["center_cam_m"][:2]))


def test_same_state_renders_identical_pixels(rig):
    tw, cam = rig
    _stand_at(tw, cam, 8.0)
    a = cam.render_rgb().copy()
    b = cam.render_rgb()
    assert np.array_equal(a, b) and a.std() > 5


def test_occluded_child_and_labels_in_render_scene(tmp_path):
    out = tmp_path / "child"
    res = CliRunner().invoke(main, ["render", "--scene", "occluded_child", "--out", str(out), "--duration", "3.5",
                                    "--fps", "4", "--no-video"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    labels = [json.loads(p.read_text()) for p in sorted((out / "labels").glob("*.json"))]
    assert len(labels) == 14 and len(list((out / "frames").glob("*.png"))) == 14
    first = labels[0]["objects"][0]
    assert first["kind"] == "child" and first["occlusion"] > 0.3, "the parked cars hide the child at first"
    assert labels[-1]["objects"][0]["occlusion"] < first["occlusion"]
    camera = json.loads((out / "camera.json").read_text())
    assert np.array(camera["P"]).shape == (3, 4)


def test_render_frames_land_on_the_first_control_tick_at_or_after_their_time(tmp_path):
    from twin.scene.compose import CameraRig
    from twin.scenarios.render_scenes import CONTROL_PERIOD_S, SceneOptions, render_script

    opts = SceneOptions(duration_s=0.15, fps=60.0, camera=CameraRig(width_px=160, height_px=90))
    summary = render_script("crossing", opts, tmp_path / "r", video=False)
    labels = [json.loads(p.read_text()) for p in sorted((tmp_path / "r" / "labels").glob("*.json"))]
    assert summary["frames"] == len(labels) == 9
    expected = [math.ceil(k / 60.0 / CONTROL_PERIOD_S - 1e-6) * CONTROL_PERIOD_S for k in range(9)]
    np.testing.assert_allclose([lab["time_s"] for lab in labels], expected, atol=1e-9)
    assert expected[5] == expected[6]                        # frames 5 and 6 are both due at the 0.1 s tick
    speeds = [lab["car_speed_mps"] for lab in labels]
    assert speeds[0] == pytest.approx(30.0 / 3.6, abs=0.05) and speeds[5] == speeds[6]


def test_dataset_is_well_formed_and_reproducible(tmp_path):
    runner = CliRunner()
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        res = runner.invoke(main, ["dataset", "--n", "6", "--seed", str(seed), "--out", str(tmp_path / name),
                                   "--val-fraction", "0.34"], catch_exceptions=False)
        assert res.exit_code == 0, res.output
    a, b, c = (tmp_path / n for n in "abc")
    data = yaml.safe_load((a / "data.yaml").read_text())
    assert data["names"] == {0: "person"} and data["train"] == "images/train" and data["val"] == "images/val"
    images = sorted(p.relative_to(a) for p in (a / "images").rglob("*.png"))
    assert len(images) == 6 and sum(1 for p in images if p.parts[1] == "val") == 2
    n_boxes = 0
    for img in images:
        label = a / "labels" / img.relative_to("images").with_suffix(".txt")
        for line in label.read_text().splitlines():
            parts = line.split()
            assert parts[0] == "0" and len(parts) == 5
            assert all(0.0 <= float(v) <= 1.0 for v in parts[1:])
            n_boxes += 1
        meta = json.loads((a / "labels3d" / img.relative_to("images").with_suffix(".json")).read_text())
        for obj in meta["objects"]:
            for key in ("bbox_visible", "truncation", "occlusion", "dimensions_hwl_m", "center_cam_m",
                        "rotation_y_rad", "alpha_rad", "distance_m"):
                assert key in obj
        assert (a / img).read_bytes() == (b / img).read_bytes(), "same seed, same files"
    assert n_boxes > 0
    assert any((a / img).read_bytes() != (c / img).read_bytes() for img in images if (c / img).exists())


def test_interrupted_dataset_leaves_nothing(tmp_path, monkeypatch):
    import twin.scenarios.dataset as ds
    calls = {"n": 0}
    real = ds.cv2.imwrite

    def failing(path, img):
        calls["n"] += 1
        if calls["n"] > 2:
            raise KeyboardInterrupt
        return real(path, img)

    monkeypatch.setattr(ds.cv2, "imwrite", failing)
    with pytest.raises(KeyboardInterrupt):
        ds.generate_dataset(ds.DatasetConfig(n=5), tmp_path / "ds", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_bench_render_reports_fps_and_ratio(tmp_path):
    out = tmp_path / "render.json"
    res = CliRunner().invoke(main, ["bench", "render", "--out", str(out), "--frames", "5", "--repeats", "1"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["fps"] > 0 and data["overhead_ratio"] > 0 and data["width_px"] == 640


def test_egl_failure_names_the_variable_and_alternatives():
    # this machine has no libOSMesa: the back end cannot start (at import, or when the renderer opens)
    code = ("import twin, mujoco, twin.sensors.camera as c\n"
            "m = mujoco.MjModel.from_xml_string('<mujoco/>')\n"
            "c.make_renderer(m, 32, 32)\n")
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    text = res.stdout + res.stderr
    assert res.returncode != 0
    assert "MUJOCO_GL='osmesa'" in text or "MUJOCO_GL=osmesa" in text
    assert "MUJOCO_GL" in text and "egl" in text and "glfw" in text, text
