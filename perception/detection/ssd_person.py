"""The SSDLite person detector (COCO SSDLite fine-tuned on twin renders and real video), on onnxruntime.

The file is an ONNX export of :class:`perception.detection.ssd_net` cut to its person channel, with a
fixed input of :data:`INPUT_HW_PX` and two outputs: ``logits`` ``[1, A]`` (one person logit per anchor) and
``boxes`` ``[1, A, 4]`` (Faster R-CNN encodings on the anchors of :mod:`perception.detection.ssd_anchors`).
Its metadata carries ``twin_family = ssd-person`` and the input size; :func:`is_ssd_person_onnx` reads it.

Per image: letterbox (aspect kept, grey padding at the right and bottom) to the input, RGB/127.5 − 1,
sigmoid scores, decode, NMS. Pure: no simulator import; needs numpy, OpenCV and onnxruntime only.
"""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from perception.detection import ssd_anchors
from perception.detection.detector import PersonDetector, _boxes, _check_int, _weights_file, make_info
from perception.detection.yolo_decode import nms
from perception.errors import WeightsError
from perception.threads import thread_budget

INPUT_HW_PX = (352, 640)
"""Network input (rows, cols), px: a 640 × 360 camera frame fills it at scale 0.978."""
FAMILY = "ssd-person"
"""The family name the file's metadata and :class:`~perception.model_info.ModelInfo` carry."""
PAD_VALUE = 127
"""Grey of the letterbox padding (0 after normalisation)."""


def letterbox(rgb: np.ndarray, input_hw=INPUT_HW_PX) -> tuple[np.ndarray, float]:
    """``rgb`` scaled to fit ``input_hw`` (aspect kept), padded at the right and bottom; and the scale."""
    h, w = rgb.shape[:2]
    H, W = input_hw
    s = min(H / h, W / w)
    nw, nh = max(1, int(round(w * s))), max(1, int(round(h * s)))
    img = cv2.resize(np.ascontiguousarray(rgb), (nw, nh), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    out = np.full((H, W, 3), PAD_VALUE, np.uint8)
    out[:nh, :nw] = img
    return out, s


def export_person_onnx(net, out_path, input_hw=INPUT_HW_PX, opset: int = 17) -> Path:
    """Write ``net`` (:func:`perception.detection.ssd_net.make_person_net`) as the detector's ONNX file."""
    import onnx
    import torch
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(out_path.name + ".tmp")
    net.eval()
    with torch.no_grad():
        torch.onnx.export(net, torch.zeros(1, 3, *input_hw), str(tmp), input_names=["image"],
                          output_names=["logits", "boxes"], opset_version=opset, dynamo=False)
    _fold_pads(tmp)
    m = onnx.load(str(tmp))
    for k, v in (("twin_family", FAMILY), ("input_hw_px", f"{input_hw[0]}x{input_hw[1]}"),
                 ("names", "{0: 'person'}")):
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(m, str(tmp))
    os.replace(tmp, out_path)
    return out_path


def _fold_pads(path: Path) -> None:
    """Constant-fold ``path`` (onnxruntime's basic level, standard ONNX ops only) and merge each zero ``Pad``
    into the ``Conv`` it feeds (ONNX convolutions take asymmetric pads; torch's do not, hence the export's
    ``Pad`` nodes). The same outputs, about a third faster on onnxruntime's CPU provider."""
    import collections

    import onnx
    import onnxruntime as ort
    from onnx import numpy_helper
    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_BASIC
    opts.optimized_model_filepath = str(path)
    opts.log_severity_level = 3
    ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    m = onnx.load(str(path))
    g = m.graph
    init = {i.name: numpy_helper.to_array(i) for i in g.initializer}
    users = collections.defaultdict(list)
    for n in g.node:
        for i in n.input:
            users[i].append(n)
    drop = []
    for n in g.node:
        if n.op_type != "Pad" or n.input[1] not in init:
            continue
        mode = [a.s for a in n.attribute if a.name == "mode"]
        value = init.get(n.input[2]) if len(n.input) > 2 and n.input[2] else None
        pads = [int(v) for v in init[n.input[1]]]
        nxt = users[n.output[0]]
        if ((mode and mode[0] != b"constant") or (value is not None and float(np.ravel(value)[0]) != 0.0)
                or len(pads) != 8 or any(pads[i] for i in (0, 1, 4, 5)) or len(nxt) != 1 or nxt[0].op_type != "Conv"):
            continue
        conv = nxt[0]
        old = [a for a in conv.attribute if a.name in ("pads", "auto_pad")]
        base = next((list(a.ints) for a in old if a.name == "pads"), [0, 0, 0, 0])
        for a in old:
            conv.attribute.remove(a)
        conv.attribute.append(onnx.helper.make_attribute(
            "pads", [base[0] + pads[2], base[1] + pads[3], base[2] + pads[6], base[3] + pads[7]]))
        conv.input[0] = n.input[0]
        drop.append(n)
    for n in drop:
        g.node.remove(n)
    onnx.save(m, str(path))


def onnx_metadata(path) -> dict:
    """The ONNX file's metadata properties (empty when it cannot be read as ONNX)."""
    try:
        import onnxruntime as ort
        opts = ort.SessionOptions()
        opts.log_severity_level = 3
        s = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        return dict(s.get_modelmeta().custom_metadata_map)
    except Exception:
        return {}


def is_ssd_person_onnx(path) -> bool:
    """Whether ``path`` is an ONNX file of this family (by its metadata)."""
    return onnx_metadata(path).get("twin_family") == FAMILY


class SsdPersonDetector(PersonDetector):
    """The SSDLite person detector on onnxruntime's CPU provider.

    Parameters
    ----------
    onnx_path : str or Path
        An ONNX file written by :func:`export_person_onnx`.
    conf, iou : float
        Score threshold and NMS IoU, in [0, 1].
    threads : int, optional
        onnxruntime intra-op threads (default: the process's budget, :func:`perception.threads.thread_budget`).
    max_det : int
        At most this many boxes per image.

    Raises
    ------
    WeightsError
        Missing, empty or corrupt file, or not of this family (metadata, inputs or outputs).
    """

    family = FAMILY
    class_name = "person"
    person_index = 0

    def __init__(self, onnx_path, conf: float = 0.25, iou: float = 0.45, threads: int | None = None,
                 max_det: int = 100) -> None:
        path = _weights_file(onnx_path, (".onnx",))
        threads = thread_budget() if threads is None else _check_int("threads", threads, 1, 1024)
        from perception.detection.ssdlite import deterministic_session
        self.session = deterministic_session(path, threads)
        meta = dict(self.session.get_modelmeta().custom_metadata_map)
        if meta.get("twin_family") != FAMILY:
            raise WeightsError(f"{path}: not an SSDLite person detector (metadata twin_family="
                               f"{meta.get('twin_family')!r}, expected {FAMILY!r})")
        try:
            hw = tuple(int(v) for v in meta["input_hw_px"].split("x"))
            assert len(hw) == 2 and min(hw) >= 32
        except Exception:
            raise WeightsError(f"{path}: metadata input_hw_px={meta.get('input_hw_px')!r} is not 'HxW'") from None
        ins = self.session.get_inputs()
        outs = [o.name for o in self.session.get_outputs()]
        if len(ins) != 1 or list(ins[0].shape) != [1, 3, *hw] or outs != ["logits", "boxes"]:
            raise WeightsError(f"{path}: expected input [1, 3, {hw[0]}, {hw[1]}] and outputs logits, boxes; got "
                               f"{[(i.name, i.shape) for i in ins]}, {outs}")
        super().__init__(f"onnxruntime:{path.name}", hw, conf, iou, max_det)
        self.path = path
        self.input_hw = hw
        self.anchors = ssd_anchors.anchors(hw)
        self.info = make_info(path, FAMILY, hw, self.class_name, self.person_index)

    def _run(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        img, s = letterbox(rgb, self.input_hw)
        x = (img.astype(np.float32) / 127.5 - 1.0).transpose(2, 0, 1)[None]
        logits, enc = self.session.run(None, {"image": np.ascontiguousarray(x)})
        return logits[0].astype(np.float64), enc[0].astype(np.float64), s

    def raw(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All anchors' (scores, boxes in ``rgb``'s pixels), before threshold and NMS."""
        logits, enc, s = self._run(rgb)
        return 1.0 / (1.0 + np.exp(-logits)), ssd_anchors.decode(enc, self.anchors) / s

    def _detect(self, rgb: np.ndarray):
        logits, enc, s = self._run(rgb)
        scores = 1.0 / (1.0 + np.exp(-logits))
        k = np.flatnonzero(scores > self.conf)       # decode only the anchors above the threshold
        if not len(k):
            return []
        boxes, scores = ssd_anchors.decode(enc[k], self.anchors[k]) / s, scores[k]
        h, w = rgb.shape[:2]
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
        ok = (boxes[:, 2] - boxes[:, 0] >= 1) & (boxes[:, 3] - boxes[:, 1] >= 1)
        boxes, scores = boxes[ok], scores[ok]
        if not len(scores):
            return []
        keep = nms(boxes.astype(np.float32), scores.astype(np.float32), self.iou, max_det=self.max_det)
        return _boxes(boxes[keep], scores[keep])
