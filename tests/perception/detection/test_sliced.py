"""Sliced inference of the COCO SSDLite (``perception.detection.sliced``).

Geometry and merge are checked without ONNX: a detector double finds white rectangles on a black frame
(connected components, exact pixel boxes in the crop it is given), so a rectangle inside a tile comes
back exactly, and one that a tile edge cuts comes back as a fragment, as a real detector would cut it.
One slow test renders the twin's static scene and runs the real network.
"""
import math

import cv2
import numpy as np
import pytest

from perception.detection.detector import Box2D
from perception.detection.sliced import (DEFAULT_LAYOUT, DEFAULT_MIN_SCORE, FAMILY, SHIPPED_SSDLITE, SliceLayout,
                                         SlicedDetector, TileRow, merge_boxes, open_ssdlite_loop_detector,
                                         road_band_layout)
from perception.detection.ssdlite import SSDLITE_SHA256, SsdliteDetector
from perception.errors import WeightsError
from perception.model_info import ModelInfo

H, W = 360, 640


class RectFinder:
    """Detector double: one box per white connected component of the crop, score 0.9 (or ``score_of``)."""

    path = "/nonexistent/fake.onnx"
    sha256 = "0" * 64
    name = "rects"

    def __init__(self, score=0.9):
        self.score = score
        self.crops = []

    def detect(self, rgb):
        self.crops.append(rgb.shape[:2])
        mask = (rgb[..., 0] > 127).astype(np.uint8)
        n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
        out = []
        for x, y, w, h, _area in stats[1:]:
            out.append(Box2D(float(x), float(y), float(x + w), float(y + h), self.score))
        return out


def _frame(*rects):
    img = np.zeros((H, W, 3), np.uint8)
    for x0, y0, x1, y1 in rects:
        img[y0:y1, x0:x1] = 255
    return img


def _layout_band_only():
    return SliceLayout((H, W), (TileRow(160, 100, 0, W, 40),))


# --- layout ----------------------------------------------------------------------------------------------


def test_default_layout_tiles():
    tiles = DEFAULT_LAYOUT.tiles()
    assert tiles[:2] == [(0, 0, 360, 360), (280, 0, 640, 360)]            # near tier: two squares
    assert tiles[2:6] == [(0, 90, 224, 314), (139, 90, 363, 314), (277, 90, 501, 314), (416, 90, 640, 314)]
    assert tiles[6:] == [(120, 116, 280, 276), (240, 116, 400, 276), (360, 116, 520, 276)]
    assert DEFAULT_LAYOUT == road_band_layout((H, W))
    for x0, y0, x1, y1 in tiles:
        assert 0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H and x1 - x0 == y1 - y0   # square, inside the frame


def test_tiles_cover_the_frame_and_the_band_with_the_overlap_asked():
    near = np.zeros((H, W), bool)
    for x0, y0, x1, y1 in DEFAULT_LAYOUT.tiles()[:2]:
        near[y0:y1, x0:x1] = True
    assert near.all()
    for row in DEFAULT_LAYOUT.rows:
        ts = row.tiles()
        assert ts[0][0] == row.x_min_px and ts[-1][2] == row.x_max_px
        for a, b in zip(ts, ts[1:]):
            assert a[2] - b[0] >= row.min_overlap_px                        # overlap of neighbours
    # the band rows hold everything from 1 m above the horizon to the feet of a 10 m (224 px) / 15 m (160 px)
    f_px = 180 / math.tan(math.radians(43.3 / 2))
    feet_10, feet_15 = 180 + f_px * 1.556 / 10, 180 + f_px * 1.556 / 15
    r224, r160 = DEFAULT_LAYOUT.rows[1], DEFAULT_LAYOUT.rows[2]
    assert r224.top_px <= 180 - f_px * 0.5 / 10 and r224.top_px + r224.tile_px >= feet_10 + 20
    assert r160.top_px <= 180 - f_px * 0.5 / 15 and r160.top_px + r160.tile_px >= feet_15 + 20


def test_row_spacing_uses_the_fewest_tiles():
    assert TileRow(100, 0, 0, 100, 0).tiles() == [(0, 0, 100, 100)]
    assert TileRow(100, 0, 0, 200, 0).tiles() == [(0, 0, 100, 100), (100, 0, 200, 100)]
    assert [t[0] for t in TileRow(100, 0, 0, 200, 10).tiles()] == [0, 50, 100]
    assert TileRow(100, 5, 20, 300, 20).tiles() == [(20, 5, 120, 105), (80, 5, 180, 105), (140, 5, 240, 105),
                                                     (200, 5, 300, 105)]


@pytest.mark.parametrize("kw, field", [
    (dict(tile_px=8), "tile_px"), (dict(tile_px=100.5), "tile_px"), (dict(top_px=-1), "top_px"),
    (dict(x_min_px=-3), "x_min_px"), (dict(x_max_px=150), "x_max_px"), (dict(min_overlap_px=51), "min_overlap_px"),
    (dict(min_overlap_px=-1), "min_overlap_px"), (dict(tile_px=True), "tile_px"),
])
def test_bad_tile_row_refused(kw, field):
    args = dict(tile_px=100, top_px=0, x_min_px=100, x_max_px=400, min_overlap_px=20) | kw
    with pytest.raises(ValueError, match=rf"^{field}=.*allowed"):
        TileRow(**args)


@pytest.mark.parametrize("kw, field", [
    (dict(rows=(TileRow(400, 0, 0, 640, 0),)), r"rows\[0\]\.tile_px"),
    (dict(rows=(TileRow(160, 250, 0, 640, 0),)), r"rows\[0\]\.top_px"),
    (dict(rows=(TileRow(160, 0, 0, 700, 0),)), r"rows\[0\]\.x_max_px"),
    (dict(frame_hw_px=(8, 640), whole_frame=True), "frame_hw_px"),
    (dict(frame_hw_px=(360,), whole_frame=True), "frame_hw_px"),
    (dict(rows=()), "rows"),
    (dict(rows=("tile",)), r"rows\[0\]"),
    (dict(whole_frame=1), "whole_frame"),
])
def test_bad_layout_refused(kw, field):
    with pytest.raises(ValueError, match=rf"^{field}"):
        SliceLayout(**({"frame_hw_px": (H, W)} | kw))


def test_bad_detector_parameters_refused():
    for kw, field in ((dict(min_score=1.5), "min_score"), (dict(iou=-0.1), "iou"), (dict(cover_ios=2), "cover_ios"),
                      (dict(edge_margin_px=100), "edge_margin_px"), (dict(min_score=math.nan), "min_score")):
        with pytest.raises(ValueError, match=rf"^{field}=.*allowed"):
            SlicedDetector(RectFinder(), DEFAULT_LAYOUT, **kw)
    with pytest.raises(TypeError, match="inner"):
        SlicedDetector(object(), DEFAULT_LAYOUT)
    with pytest.raises(TypeError, match="layout"):
        SlicedDetector(RectFinder(), [(0, 0, 10, 10)])
    det = SlicedDetector(RectFinder(), DEFAULT_LAYOUT)
    with pytest.raises(ValueError, match="layout is for frames"):
        det.detect(np.zeros((480, 640, 3), np.uint8))


# --- back-mapping and merge ------------------------------------------------------------------------------


def test_back_mapping_is_exact():
    fake = RectFinder()
    det = SlicedDetector(fake, _layout_band_only())
    rect = (215, 150, 226, 190)                       # 11 × 40 px: inside the tile x 120–280 only
    raw = det.detect_raw(_frame(rect))
    assert fake.crops == [(160, 160)] * len(det.tiles())
    assert [(tuple(b.xyxy), t) for b, t in raw] == [(rect, (120, 100, 280, 260))]
    assert det.detect(_frame(rect)) == [Box2D(*rect, 0.9)]


def test_duplicates_from_overlapping_tiles_are_merged():
    det = SlicedDetector(RectFinder(), DEFAULT_LAYOUT)
    rect = (300, 180, 312, 220)                       # in both near squares, two 224 tiles and two 160 tiles
    raw = det.detect_raw(_frame(rect))
    assert [t for _, t in raw] == [(0, 0, 360, 360), (280, 0, 640, 360), (139, 90, 363, 314), (277, 90, 501, 314),
                                   (240, 116, 400, 276)]
    assert [tuple(b.xyxy) for b in det.detect(_frame(rect))] == [rect]


def test_fragments_cut_by_an_interior_tile_edge_are_dropped_when_a_whole_box_exists():
    det = SlicedDetector(RectFinder(), SliceLayout((H, W), (TileRow(360, 0, 0, W, 0), TileRow(160, 100, 0, W, 0))))
    # tiles of the 160 row: x 0–160, 160–320 (x 320 at the edge of neighbours), ...; the rectangle straddles x = 160
    rect = (150, 150, 170, 200)
    raw = det.detect_raw(_frame(rect))
    assert {tuple(b.xyxy) for b, _ in raw} >= {(150, 150, 160, 200), (160, 150, 170, 200), rect}
    assert [tuple(b.xyxy) for b in det.detect(_frame(rect))] == [rect]


def test_uncovered_fragments_side_cut_kept_bottom_cut_dropped():
    det = SlicedDetector(RectFinder(), SliceLayout((H, W), (TileRow(160, 100, 0, W, 0),)))
    side = (150, 150, 170, 200)                       # cut by the x = 160 edge: two fragments, joined
    assert {tuple(b.xyxy) for b, _ in det.detect_raw(_frame(side))} == {(150, 150, 160, 200), (160, 150, 170, 200)}
    assert [tuple(b.xyxy) for b in det.detect(_frame(side))] == [side]
    bottom = (400, 230, 420, 300)                     # feet below the tiles' bottom edge (y 260)
    assert det.detect(_frame(bottom)) == []
    # the same fragments with a whole box from a bigger pass: only the whole one
    found = [(Box2D(400, 230, 420, 260, 0.95), (320, 100, 480, 260)),
             (Box2D(399, 229, 421, 301, 0.6), (0, 0, 640, 360))]
    assert merge_boxes(found, (H, W)) == [Box2D(399, 229, 421, 301, 0.6)]


def test_merge_keeps_the_most_zoomed_box_and_the_best_score():
    coarse = (Box2D(309, 170, 326, 228, 0.98), (0, 0, 360, 360))
    fine = (Box2D(315, 176, 331, 228, 0.80), (240, 116, 400, 276))
    other = (Box2D(500, 170, 517, 228, 0.7), (280, 0, 640, 360))
    assert Box2D(309, 170, 326, 228, 0).iou(Box2D(315, 176, 331, 228, 0)) < 0.5   # plain NMS would keep both
    out = merge_boxes([coarse, fine, other], (H, W))
    assert out == [Box2D(315, 176, 331, 228, 0.98), Box2D(500, 170, 517, 228, 0.7)]


def test_a_child_in_front_of_an_adult_is_not_merged():
    adult = (Box2D(300, 100, 340, 260, 0.9), (0, 0, 360, 360))
    child = (Box2D(305, 180, 335, 262, 0.8), (0, 0, 360, 360))     # inside the adult's box, half as tall
    assert len(merge_boxes([adult, child], (H, W))) == 2


def test_two_separate_people_and_empty_input():
    assert merge_boxes([], (H, W)) == []
    det = SlicedDetector(RectFinder(), DEFAULT_LAYOUT)
    assert det.detect(_frame()) == []
    a, b = (200, 170, 212, 215), (420, 175, 430, 210)
    assert sorted(tuple(x.xyxy) for x in det.detect(_frame(a, b))) == [a, b]


def test_score_threshold_and_order():
    det = SlicedDetector(RectFinder(score=0.2), DEFAULT_LAYOUT)
    assert det.detect(_frame((300, 180, 312, 220))) == []
    assert DEFAULT_MIN_SCORE == det.min_score == det.conf


def test_deterministic():
    det = SlicedDetector(RectFinder(), DEFAULT_LAYOUT)
    img = _frame((100, 150, 130, 260), (300, 180, 312, 220), (350, 170, 362, 215))
    assert det.detect(img) == det.detect(img)


# --- the real network -------------------------------------------------------------------------------------


def test_info_and_the_loop_detector():
    det = open_ssdlite_loop_detector()
    assert det.info == ModelInfo(role="detector", path=str(SHIPPED_SSDLITE.resolve()), sha256=SSDLITE_SHA256,
                                 family=FAMILY, input_hw_px=(300, 300), class_name="person", class_index=1)
    assert det.info.family == "coco-ssdlite" and det.passes == 9 and det.layout == DEFAULT_LAYOUT
    assert det.name.startswith("sliced[9]:ssdlite:") and det.imgsz == (300, 300)
    assert det.detect(np.full((H, W, 3), 114, np.uint8)) == []
    with pytest.raises(ValueError, match="frame_hw"):
        open_ssdlite_loop_detector((480, 640), layout=DEFAULT_LAYOUT)
    with pytest.raises(ValueError, match="threads"):
        open_ssdlite_loop_detector(threads=0)


def test_the_loop_detector_refuses_another_file_as_the_shipped_one(tmp_path):
    bad = tmp_path / "x.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(WeightsError):
        open_ssdlite_loop_detector(onnx_path=bad)
    # the sha256 check is for the shipped file: a wrong-hash copy given as the shipped path is refused
    with pytest.raises(WeightsError, match="sha256"):
        SsdliteDetector(bad, expected_sha256=SSDLITE_SHA256)


def _render_static(range_m: float, seed: int = 0, lighting: str = "day"):
    """One frame of the static test (``twin eval-perception``): an adult ``range_m`` in front of the camera."""
    from twin.scene.compose import CameraRig, SceneSpec
    from twin.scene.pedestrian import Motion, PedestrianSpec, random_appearance
    from twin.scene.road import RoadSpec
    from twin.scenarios.perception_eval import EVAL_SEED_TAG, LIGHTINGS
    from twin.sensors.camera import Camera
    from twin.sensors.ground_truth import pedestrian_labels
    from twin.sim import Twin, TwinConfig
    rng = np.random.default_rng([EVAL_SEED_TAG, seed, LIGHTINGS.index(lighting)])
    rig = CameraRig()
    ped = PedestrianSpec(Motion(start=(rig.x_m + range_m, rig.lateral_m), heading_rad=math.pi),
                         appearance=random_appearance(rng), height_scale=float(rng.uniform(0.92, 1.08)))
    road = RoadSpec(length_m=120.0, seed=int(rng.integers(1 << 30)))
    twin = Twin(TwinConfig(scene=SceneSpec(road=road, pedestrians=(ped,), lighting=lighting, camera=rig)))
    cam = Camera(twin.model, twin.data, rig.width_px, rig.height_px, twin.pedestrians.geom_owner)
    try:
        twin.reset(speed_mps=0.0)
        twin.pedestrians.update(0.0)
        rgb = cam.render_rgb().copy()
        label = pedestrian_labels(cam, twin.pedestrians, 0.0, full_silhouettes=False)[0]["bbox_visible"]
    finally:
        cam.close()
    return rgb, np.asarray(label, float)


@pytest.mark.slow
@pytest.mark.parametrize("range_m", [20.0, 25.0])
def test_a_far_pedestrian_is_found_sliced_but_not_whole_frame(range_m):
    rgb, label = _render_static(range_m)
    assert label[3] - label[1] < 45                           # ≈ 33–41 px tall
    sliced = open_ssdlite_loop_detector()
    whole = SsdliteDetector(SHIPPED_SSDLITE, expected_sha256=SSDLITE_SHA256, min_score=DEFAULT_MIN_SCORE)

    def hit(boxes):
        return any(Box2D(*label, 0).iou(b) >= 0.5 for b in boxes)

    assert hit(sliced.detect(rgb)), f"sliced SSDLite misses the {range_m:g} m pedestrian"
    assert not hit(whole.detect(rgb)), f"the whole-frame SSDLite finds the {range_m:g} m pedestrian after all"
