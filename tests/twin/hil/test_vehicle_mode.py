"""Vehicle mode: frames from a video file through the real perception pipeline, the speed from an ECU's reports
on a virtual bus standing in for the car, commands back on the bus."""
import math

import numpy as np
import pytest

from controllers.dbw.bridge import DbwBridge
from twin.hil.closed_loop import LockStep
from controllers.dbw.codec import decode_frame
from twin.hil.ecu import SimulatedEcu
from controllers.dbw.errors import HilConfigError
from controllers.dbw.vehicle_mode import FrameSource, camera_from_rig
from twin.hil.vehicle_run import build_vehicle_loop
from twin.scenarios.braking import BrakeScenario


def test_camera_model_from_the_rig_matches_the_twin_camera(paper_twin):
    from twin.sensors.camera import Camera
    rig = paper_twin.config.scene.camera
    cam = Camera(paper_twin.model, paper_twin.data, rig.width_px, rig.height_px)
    try:
        twin_model = cam.model_in_car()
    finally:
        cam.close()
    ours = camera_from_rig(rig, rig.width_px, rig.height_px)
    assert np.allclose(ours.K, twin_model.K, atol=1e-6)
    assert np.allclose(np.asarray(ours.rotation_car_from_cam), np.asarray(twin_model.rotation_car_from_cam), atol=1e-6)
    assert np.allclose(ours.position_in_car_m, twin_model.position_in_car_m, atol=1e-6)


def test_frame_source_refuses_missing_or_ambiguous_inputs(tmp_path):
    with pytest.raises(HilConfigError, match="exactly one"):
        FrameSource()
    with pytest.raises(HilConfigError, match="no such file"):
        FrameSource(video=tmp_path / "none.mp4")
    (tmp_path / "junk.mp4").write_bytes(b"not a video")
    with pytest.raises(HilConfigError, match="could not open"):
        FrameSource(video=tmp_path / "junk.mp4")


@pytest.mark.slow
def test_vehicle_mode_runs_the_pipeline_on_video_frames_and_brakes_over_the_bus(paper_twin, buses, tmp_path):
    import cv2

    from twin.scene.pedestrian import Motion
    from twin.scenarios.braking import scene_for
    from twin.scenarios.camera_loop import camera_pedestrian
    from twin.sensors.camera import Camera
    from twin.sim import Twin
    # 1 s of 15 Hz video from the roof camera: the car at standstill, a pedestrian 14 m ahead of the mount
    cam_cfg = BrakeScenario(perception="camera", pedestrian_distance_m=14.0)
    render_twin = Twin(scene_for(cam_cfg))
    render_twin.reset(speed_mps=0.0)
    mount = render_twin.mount_pos()
    ped = camera_pedestrian(float(mount[0]) + 14.0, float(mount[1]), 0)
    render_twin.pedestrians.set_motion(0, Motion(start=(float(mount[0]) + 14.0, float(mount[1])),
                                                 heading_rad=ped.motion.heading_rad))
    render_twin.pedestrians.update(0.0)
    rig = render_twin.config.scene.camera
    cam = Camera(render_twin.model, render_twin.data, rig.width_px, rig.height_px)
    video = tmp_path / "drive.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 15.0, (rig.width_px, rig.height_px))
    frame = cam.render_rgb()
    for _ in range(15):
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()
    cam.close()

    # the car: an ECU on the virtual bus rolling at 8.13 m/s; the computer: bridge + pipeline + controller
    cfg = BrakeScenario()
    paper_twin.reset(speed_mps=cfg.speed_mps)
    bridge, ecu = DbwBridge(buses[0]), SimulatedEcu(paper_twin, buses[1])
    frames = FrameSource(video=video)
    try:
        loop = build_vehicle_loop(cfg, bridge, frames, {}, perception_deadline_s=0.5, synchronous=True)
        step = LockStep(bridge, ecu, loop.controller)
        listener = buses[2]
        for _ in range(int(1.2 / 0.02)):
            step.tick()
    finally:
        frames.close()
    assert len(loop.rows) == 15                                   # every frame went through the pipeline
    assert sum(r["detections"] > 0 for r in loop.rows) >= 12
    ranges = [r["range_m"] for r in loop.rows if math.isfinite(r["range_m"])]
    assert ranges and abs(np.median(ranges) - 14.0) < 2.0
    assert loop.node.onset_s is not None and loop.node.onset_s < 0.6
    heard = list(iter(lambda: listener.recv(timeout=0.0), None))
    brake = [decode_frame(m).signals for m in heard if m.arbitration_id == 0x060]
    assert max(s["PCMD"] for s in brake if s["EN"]) / 65535 > 0.25      # a hard PEDAL brake went on the bus
    info = [decode_frame(m).signals for m in heard if m.arbitration_id == 0x074]
    assert max(s["BRK_TRQ_ACT"] for s in info) > 1000.0                  # and the "car" braked
    assert bridge.feedback.speed_mps < cfg.speed_mps - 0.5
    assert loop.frames_done and bridge.failsafe_reason is None
    # a still video while the car rolls: the tracker sees the pedestrian keep its distance, so the controller
    # lets go again — the commands follow the frames, not the truth
