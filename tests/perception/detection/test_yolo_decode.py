"""YOLO pre/post-processing on synthetic arrays: letterbox, both output layouts, NMS."""
import itertools

import numpy as np
import pytest

from perception.detection.yolo_decode import (LAYOUT_ULTRALYTICS, LAYOUT_YOLOV5, PAD_VALUE, LetterboxParams, box_iou, decode,
                                    decode_ultralytics, decode_yolov5, detect_layout, letterbox, nms,
                                    scale_boxes_back, xywh_to_xyxy)

# Hand-built candidates, input pixels (cx, cy, w, h) and (obj, class scores) for nc = 3 (person, car, bus).
#   A: person, the best box            v5 score 0.9*0.9 = 0.81
#   B: person, A shifted 4 px          0.8*0.8 = 0.64, IoU(A, B) ≈ 0.82 → suppressed by A
#   C: a car (person is not its best)  dropped by the class rule
#   D: person below conf               0.5*0.4 = 0.20 < 0.25
#   E: person, apart from A            0.7*0.7 = 0.49
#   F: person score 0.4 > conf, but its best class is bus → dropped (best-class rule)
CANDIDATES = [
    # cx,   cy,   w,    h,   obj,  person, car,  bus
    (100., 100., 40., 80., 0.90, 0.90, 0.05, 0.05),
    (104., 100., 40., 80., 0.80, 0.80, 0.10, 0.10),
    (300., 200., 60., 40., 0.90, 0.10, 0.90, 0.00),
    (200., 300., 30., 60., 0.50, 0.40, 0.30, 0.30),
    (250., 100., 30., 60., 0.70, 0.70, 0.20, 0.10),
    (400., 300., 50., 50., 1.00, 0.40, 0.00, 0.60),
]
EXPECTED_XYXY = np.array([[80., 60., 120., 140.], [235., 70., 265., 130.]])  # A then E
N_ROWS = 64  # the rest of the candidates are all-zero rows


def v5_output(rows=CANDIDATES, n=N_ROWS):
    """[1, N, 5 + nc]: obj and class probabilities as given (score = obj * cls)."""
    out = np.zeros((1, n, 8), np.float32)
    out[0, :len(rows)] = np.array(rows, np.float32)
    return out


def ultralytics_output(rows=CANDIDATES, n=N_ROWS):
    """[1, 4 + nc, N]: class scores = obj * cls of the v5 rows (the same final scores)."""
    r = np.array(rows, np.float64)
    cols = np.concatenate([r[:, :4], r[:, 5:] * r[:, 4:5]], axis=1)
    out = np.zeros((1, n, 7), np.float32)
    out[0, :len(rows)] = cols
    return out.transpose(0, 2, 1).copy()


def _decode_nms(boxes, scores, iou=0.45):
    keep = nms(boxes, scores, iou)
    return boxes[keep], scores[keep]


@pytest.mark.parametrize("layout", [LAYOUT_YOLOV5, LAYOUT_ULTRALYTICS])
def test_decode_known_boxes_after_nms(layout):
    out = v5_output() if layout == LAYOUT_YOLOV5 else ultralytics_output()
    fn = decode_yolov5 if layout == LAYOUT_YOLOV5 else decode_ultralytics
    boxes, scores = fn(out, conf=0.25, person_index=0)
    # before NMS: A, B, E survive the class and score rules (in output order)
    np.testing.assert_allclose(scores, [0.81, 0.64, 0.49], atol=1e-6)
    b, s = _decode_nms(boxes, scores)
    np.testing.assert_allclose(b, EXPECTED_XYXY, atol=1e-4)
    np.testing.assert_allclose(s, [0.81, 0.49], atol=1e-6)
    # the generic entry point finds the layout by itself, with and without nc
    for nc in (None, 3):
        b2, s2 = decode(out, 0.25, 0, nc=nc)
        np.testing.assert_array_equal(b2, boxes)
        np.testing.assert_array_equal(s2, scores)


@pytest.mark.parametrize("layout", [LAYOUT_YOLOV5, LAYOUT_ULTRALYTICS])
def test_decode_other_person_index_and_thresholds(layout):
    out = v5_output() if layout == LAYOUT_YOLOV5 else ultralytics_output()
    fn = decode_yolov5 if layout == LAYOUT_YOLOV5 else decode_ultralytics
    boxes, scores = fn(out, conf=0.25, person_index=1)  # "car" as the wanted class: only C
    np.testing.assert_allclose(boxes, [[270., 180., 330., 220.]], atol=1e-4)
    np.testing.assert_allclose(scores, [0.81], atol=1e-6)
    boxes, scores = fn(out, conf=0.5, person_index=0)  # E (0.49) drops out
    np.testing.assert_allclose(scores, [0.81, 0.64], atol=1e-6)
    boxes, scores = fn(out, conf=0.0, person_index=0)  # everything whose best class is person (zero rows: no)
    np.testing.assert_allclose(scores, [0.81, 0.64, 0.20, 0.49], atol=1e-6)
    assert boxes.shape == (4, 4)
    boxes, scores = fn(out, conf=1.0, person_index=0)
    assert boxes.shape == (0, 4) and scores.shape == (0,)


def test_decode_rejects_bad_arguments():
    out = v5_output()
    with pytest.raises(ValueError, match="conf"):
        decode_yolov5(out, conf=1.5, person_index=0)
    with pytest.raises(ValueError, match=r"person_index=3: allowed integer range \[0, 2\]"):
        decode_yolov5(out, conf=0.25, person_index=3)
    with pytest.raises(ValueError, match="batch-1"):
        decode_yolov5(np.zeros((2, 10, 8)), 0.25, 0)
    with pytest.raises(ValueError, match="channels"):
        decode_ultralytics(np.zeros((1, 4, 100)), 0.25, 0)
    with pytest.raises(ValueError, match="layout"):
        decode(out, 0.25, 0, layout="yolov9")


def test_detect_layout_rules():
    assert detect_layout((1, 25200, 85)) == LAYOUT_YOLOV5  # YOLOv5 repo, COCO, 640 px
    assert detect_layout((1, 84, 8400)) == LAYOUT_ULTRALYTICS  # YOLOv8 / YOLOv5u, COCO, 640 px
    assert detect_layout((1, 5, 3549)) == LAYOUT_ULTRALYTICS  # one class, 416 px
    assert detect_layout((1, 10647, 6)) == LAYOUT_YOLOV5  # one class, 416 px
    # with nc known, the axis that has the channel count decides even against the smaller-axis rule
    assert detect_layout((1, 3, 7), nc=2) == LAYOUT_YOLOV5  # (absurd N = 3, but the rule is the rule)
    assert detect_layout((1, 9, 7), nc=5) == LAYOUT_ULTRALYTICS
    # both axes fit (N = 5 + nc or 4 + nc): smaller axis is the channel axis
    assert detect_layout((1, 5, 6), nc=1) == LAYOUT_ULTRALYTICS
    # the transposed ultralytics layout is misread without nc, refused with it
    assert detect_layout((1, 8400, 84)) == LAYOUT_YOLOV5
    with pytest.raises(ValueError, match="fits neither layout for nc=80"):
        detect_layout((1, 8400, 84), nc=80)
    with pytest.raises(ValueError, match="ambiguous"):
        detect_layout((1, 50, 50))
    for bad in [(25200, 85), (2, 84, 8400), (1, 1, 84, 8400)]:
        with pytest.raises(ValueError, match="batch-1 3-D"):
            detect_layout(bad)
    with pytest.raises(ValueError, match="at least 5 channels"):
        detect_layout((1, 4, 100))
    with pytest.raises(ValueError, match="at least 6 channels"):
        detect_layout((1, 100, 5))
    with pytest.raises(ValueError, match="nc=0"):
        detect_layout((1, 84, 8400), nc=0)


def _nms_reference(boxes, scores, thr):
    """Textbook greedy NMS, one pair at a time."""
    def iou(a, b):
        iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
        ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
        inter = iw * ih
        union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
        return inter / union if union > 0 else 0.0
    order = sorted(range(len(scores)), key=lambda i: (-scores[i], i))
    keep = []
    for i in order:
        if all(iou(boxes[i], boxes[k]) <= thr for k in keep):
            keep.append(i)
    return keep


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("thr", [0.0, 0.3, 0.45, 0.7, 1.0])
def test_nms_matches_brute_force(seed, thr):
    rng = np.random.default_rng(seed)
    n = 60
    xy = rng.uniform(0, 200, (n, 2))
    wh = rng.uniform(5, 80, (n, 2))
    boxes = np.concatenate([xy, xy + wh], axis=1)
    scores = rng.permutation(n) / n + rng.uniform(0, 1e-3, n)  # distinct
    got = nms(boxes, scores, thr)
    assert got.tolist() == _nms_reference(boxes.tolist(), scores.tolist(), thr)
    assert got.dtype == np.int64
    assert nms(boxes, scores, thr, max_det=3).tolist() == got[:3].tolist()


def test_nms_edge_cases():
    assert nms(np.zeros((0, 4)), np.zeros(0), 0.5).shape == (0,)
    # identical boxes: the best one only; equal scores: lower index first
    b = np.array([[0, 0, 10, 10]] * 3, float)
    assert nms(b, np.array([0.2, 0.9, 0.9]), 0.5).tolist() == [1]
    # zero-area boxes never suppress each other
    z = np.array([[5, 5, 5, 5], [5, 5, 5, 5]], float)
    assert nms(z, np.array([0.5, 0.4]), 0.5).tolist() == [0, 1]
    with pytest.raises(ValueError, match="iou_threshold"):
        nms(b, np.ones(3), 1.2)
    with pytest.raises(ValueError, match="must match"):
        nms(b, np.ones(2), 0.5)
    with pytest.raises(ValueError, match="max_det"):
        nms(b, np.ones(3), 0.5, max_det=0)


def test_box_iou_and_xywh():
    a = np.array([[0, 0, 10, 10]], float)
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 10, 10]], float)
    np.testing.assert_allclose(box_iou(a, b), [[50 / 150, 0.0, 1.0]])
    np.testing.assert_allclose(xywh_to_xyxy([[10, 20, 4, 6]]), [[8, 17, 12, 23]])


@pytest.mark.parametrize("orig_hw, new_shape, auto", [
    ((480, 640), 416, False), ((480, 640), 416, True), ((333, 517), (320, 416), False),
    ((1000, 200), 256, True), ((100, 100), 320, False), ((416, 416), 416, False), ((37, 901), (64, 640), True),
])
def test_letterbox_and_scale_back_round_trip(orig_hw, new_shape, auto):
    rng = np.random.default_rng(sum(orig_hw))
    img = rng.integers(0, 256, orig_hw + (3,), dtype=np.uint8)
    out, params = letterbox(img, new_shape, stride=32, auto=auto)
    assert isinstance(params, LetterboxParams)
    scale, pad_x, pad_y = params
    nh, nw = (new_shape, new_shape) if isinstance(new_shape, int) else new_shape
    rh, rw = max(round(orig_hw[0] * scale), 1), max(round(orig_hw[1] * scale), 1)
    assert scale == min(nh / orig_hw[0], nw / orig_hw[1])
    if auto:  # the smallest stride-multiple padding
        assert out.shape[:2] == (rh + (nh - rh) % 32, rw + (nw - rw) % 32)
    else:
        assert out.shape[:2] == (nh, nw)
    assert out.dtype == np.uint8 and out.flags["C_CONTIGUOUS"]
    # padding is grey, the resized image sits at (pad_y, pad_x), the extra odd pixel goes right / bottom
    assert (out[:pad_y] == PAD_VALUE).all() and (out[:, :pad_x] == PAD_VALUE).all()
    assert (out[pad_y + rh:] == PAD_VALUE).all() and (out[:, pad_x + rw:] == PAD_VALUE).all()
    assert out.shape[0] - rh - pad_y - pad_y in (0, 1) and out.shape[1] - rw - pad_x - pad_x in (0, 1)
    # boxes drawn in the original → letterboxed coordinates → back
    xy = rng.uniform(0, 1, (20, 2)) * [orig_hw[1], orig_hw[0]]
    boxes = np.concatenate([xy, xy + rng.uniform(0, 1, (20, 2)) * [orig_hw[1] - xy[:, 0].max(),
                                                                    orig_hw[0] - xy[:, 1].max()]], axis=1)
    fwd = boxes.copy()
    fwd[:, [0, 2]] = fwd[:, [0, 2]] * (rw / orig_hw[1]) + pad_x
    fwd[:, [1, 3]] = fwd[:, [1, 3]] * (rh / orig_hw[0]) + pad_y
    np.testing.assert_allclose(scale_boxes_back(fwd, params, img.shape), boxes, atol=1e-9)


def test_letterbox_content_is_the_resized_image():
    img = np.zeros((240, 320, 3), np.uint8)
    img[:, :160] = (255, 0, 0)
    out, (scale, px, py) = letterbox(img, 640)
    assert scale == 2.0 and (px, py) == (0, 80) and out.shape == (640, 640, 3)
    assert (out[80:560, :318] == (255, 0, 0)).all() and (out[80:560, 322:] == 0).all()
    same, p = letterbox(img, (240, 320))
    assert p == (1.0, 0, 0) and np.array_equal(same, img)


def test_scale_back_clips_to_image():
    params = LetterboxParams(0.5, 0, 40)
    got = scale_boxes_back([[-10, 20, 350, 400]], params, (480, 640))
    np.testing.assert_allclose(got, [[0, 0, 640, 480]])
    assert scale_boxes_back(np.zeros((0, 4)), params, (480, 640)).shape == (0, 4)


def test_letterbox_rejects_bad_input():
    img = np.zeros((10, 10, 3), np.uint8)
    with pytest.raises(ValueError, match=r"rgb.shape=\(10, 10\)"):
        letterbox(np.zeros((10, 10), np.uint8), 32)
    with pytest.raises(ValueError, match="rgb.dtype=float32"):
        letterbox(img.astype(np.float32), 32)
    with pytest.raises(TypeError, match="numpy array"):
        letterbox([[0]], 32)
    for bad in (0, -32, (32,), (32, 0), "x"):
        with pytest.raises(ValueError, match="new_shape"):
            letterbox(img, bad)
    with pytest.raises(ValueError, match="stride"):
        letterbox(img, 32, stride=0)
    with pytest.raises(ValueError, match="orig_shape"):
        scale_boxes_back(np.zeros((1, 4)), LetterboxParams(1.0, 0, 0), (0, 10))


def test_permutations_of_candidates_give_the_same_result():
    # the decoded set must not depend on where the candidates sit among the N rows
    base_b, base_s = _decode_nms(*decode_yolov5(v5_output(), 0.25, 0))
    for perm in itertools.islice(itertools.permutations(range(len(CANDIDATES))), 0, 720, 97):
        rows = [CANDIDATES[i] for i in perm]
        b, s = _decode_nms(*decode_ultralytics(ultralytics_output(rows), 0.25, 0))
        np.testing.assert_allclose(b, base_b, atol=1e-4)
        np.testing.assert_allclose(s, base_s, atol=1e-6)
