"""The COCO SSDLite rebuilt in torch (perception.detection.ssd_net) and its anchors (ssd_anchors)."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.detection import ssd_anchors as A
from perception.detection.ssd_net import same_pads

REPO = Path(__file__).resolve().parents[3]
SSDLITE = REPO / "assets" / "weights" / "ssdlite_mobilenet_v2_coco.onnx"


def test_anchors_at_300_px_are_the_graphs_own_constant():
    import onnx
    from onnx import numpy_helper
    m = onnx.load(str(SSDLITE))
    const = [numpy_helper.to_array(i) for i in m.graph.initializer if i.name == "Postprocessor/ExpandDims:0"][0][0]
    xy = A.to_xyxy(A.anchors((300, 300))) / 300.0
    assert np.abs(xy[:, [1, 0, 3, 2]] - const).max() < 1e-4


def test_anchor_sizes_stay_in_pixels_on_a_larger_input():
    a300, a640 = A.anchors((300, 300)), A.anchors((352, 640))
    assert A.feature_shapes((352, 640)) == [(22, 40), (11, 20), (6, 10), (3, 5), (2, 3), (1, 2)]
    assert len(a640) == sum(h * w * k for (h, w), k in zip(A.feature_shapes((352, 640)), (3, 6, 6, 6, 6, 6)))
    assert np.allclose(a300[0, 2:], a640[0, 2:])          # the 30-px square of the first map
    assert np.allclose(sorted(set(np.round(a640[:, 2], 3))), sorted(set(np.round(a300[:, 2], 3))))


def test_box_coder_round_trip():
    anc = A.anchors((352, 640))[::97]
    rng = np.random.default_rng(0)
    boxes = np.stack([anc[:, 0] - 10, anc[:, 1] - 30, anc[:, 0] + rng.uniform(5, 40, len(anc)),
                      anc[:, 1] + rng.uniform(5, 90, len(anc))], 1)
    assert np.allclose(A.decode(A.encode(boxes, anc), anc), boxes, atol=1e-6)


@pytest.mark.parametrize("size, k, s, pads", [(300, 3, 2, (0, 1)), (75, 3, 2, (1, 1)), (40, 3, 1, (1, 1)),
                                              (10, 1, 1, (0, 0)), (3, 3, 2, (1, 1))])
def test_same_padding_is_tensorflows(size, k, s, pads):
    assert same_pads(size, k, s) == pads


@pytest.mark.slow
def test_torch_rebuild_gives_the_onnx_graphs_boxes_and_scores():
    """At the graph's own 300 × 300 the rebuilt net's best person box and score are the ONNX graph's."""
    import onnxruntime as ort
    import torch
    from perception.detection.ssd_net import make_person_net
    from twin.scenarios.real_photos import bundled_photos
    bus = [p for p in bundled_photos() if p.name == "bus"][0]
    rgb = cv2.imread(str(bus.path))[:, :, ::-1]
    small = cv2.resize(np.ascontiguousarray(rgb), (300, 300))
    net = make_person_net(SSDLITE).eval()
    x = torch.from_numpy(small.astype(np.float32) / 127.5 - 1).permute(2, 0, 1)[None]
    with torch.no_grad():
        logits, enc = net(x)
    scores = torch.sigmoid(logits[0]).numpy()
    boxes = A.decode(enc[0].numpy().astype(np.float64), A.anchors((300, 300))) / 300.0
    s = ort.InferenceSession(str(SSDLITE), providers=["CPUExecutionProvider"])
    n, sc, bx, cl = s.run(None, {"image_tensor:0": small[None]})
    best = int(np.argmax(scores))
    assert scores[best] == pytest.approx(float(sc[0][0]), abs=1e-4)
    assert np.allclose(boxes[best], bx[0][0][[1, 0, 3, 2]], atol=2e-3)
