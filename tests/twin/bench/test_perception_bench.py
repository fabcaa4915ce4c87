"""``twin bench perception``'s ``coco_ssdlite`` block (:func:`twin.bench.perception.bench_coco_ssdlite`)."""
import numpy as np

from perception.camera_model import PinholeCamera
from twin.bench.perception import bench_coco_ssdlite

ROT_CAR_FROM_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # car from cam


def test_coco_ssdlite_block_times_sliced_whole_frame_and_pipeline():
    cam = PinholeCamera.from_fovy(640, 360, 43.3, ROT_CAR_FROM_CAM, (0.3, -1.4, 1.226), 1.556)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (360, 640, 3), dtype=np.uint8) for _ in range(4)]
    r = bench_coco_ssdlite(frames, cam, warmup=1)
    assert r["passes"] == len(r["tiles_px"]) == 9
    assert r["detector"]["family"] == "coco-ssdlite" and r["detector"]["class_index"] == 1
    assert r["sliced_detect_ms"] > r["whole_frame_detect_ms"] > 0
    assert r["sliced_over_whole_frame_ratio"] > 1.5
    assert set(r["pipeline_median_ms"]) == {"detector_ms", "box3d_ms", "ranging_ms", "tracker_ms", "total_ms"}
    assert r["pipeline_median_ms"]["total_ms"] >= r["pipeline_median_ms"]["detector_ms"] > 0
