"""COCO SSDLite-MobileNetV2 (TensorFlow Object Detection API export) run by onnxruntime: person boxes.

A detector trained only on real photographs (COCO), used to ask whether the twin's pedestrians look
like people to the real world (``twin eval-realism``, :mod:`perception.detection.realism`). The shipped file is
``assets/weights/ssdlite_mobilenet_v2_coco.onnx`` (model card in ``assets/weights/README.md``).

The graph's interface (the Object Detection API's export, converted with tf2onnx):

* input ``image_tensor:0`` — uint8 ``[1, H, W, 3]``, RGB; this module resizes every image to
  :data:`INPUT_PX` × :data:`INPUT_PX` first (the network's own size; the graph would resize too);
* outputs ``num_detections:0`` ``[1]``, ``detection_scores:0`` ``[1, K]`` (highest first),
  ``detection_boxes:0`` ``[1, K, 4]`` as ``[y_min, x_min, y_max, x_max]`` normalised to the input,
  ``detection_classes:0`` ``[1, K]`` with COCO category ids (person = :data:`COCO_PERSON_ID`). NMS is
  inside the graph.

Pure: no simulator import. Images are ``(H, W, 3)`` uint8 **RGB**; boxes are :class:`Box2D` in the
image's pixels (x right, y down), as :mod:`perception.detection.detector` returns them.
"""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from perception.detection.detector import Box2D
from perception.errors import WeightsError
from perception.model_info import file_sha256  # re-exported (in __all__)
from perception.detection.yolo_decode import _check_image

INPUT_PX = 300
"""Side of the square network input, px (the model was trained at 300 × 300)."""
COCO_PERSON_ID = 1
"""COCO category id of "person" (the Object Detection API's label map is 1-based)."""
SSDLITE_SHA256 = "5eb590e8b1b16f45f6a4c0fbf9065eaca7d796a32719fa0fe29674fd43636d64"
"""sha256 of the shipped ``ssdlite_mobilenet_v2_coco.onnx``."""
INPUT_NAME = "image_tensor:0"
OUTPUT_NAMES = ("num_detections:0", "detection_scores:0", "detection_boxes:0", "detection_classes:0")
"""Names of the graph's input and outputs (TensorFlow Object Detection API)."""


def deterministic_session(path, threads: int):
    """An onnxruntime CPU session that gives the same outputs for the same input on a machine: ``threads``
    intra-op threads, sequential execution, deterministic compute, no spinning pool threads between runs.

    Raises
    ------
    WeightsError
        The file cannot be loaded as an ONNX model.
    """
    import onnxruntime as ort
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.use_deterministic_compute = True
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # InvalidProtobuf, Fail, InvalidGraph, ...
        raise WeightsError(f"{path}: cannot load as an ONNX model ({type(e).__name__}: {e})") from e


def boxes_to_pixels(boxes_yxyx: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """Normalised ``[y_min, x_min, y_max, x_max]`` boxes → pixel ``[x_min, y_min, x_max, y_max]``.

    Parameters
    ----------
    boxes_yxyx : (K, 4) array
        Boxes as the Object Detection API writes them, each coordinate a fraction of the input's side.
    width_px, height_px : int
        Size of the image the boxes are wanted in (the original image, not the 300 × 300 input: the
        normalised coordinates do not change with the resize).

    Returns
    -------
    (K, 4) float64 array
        Pixel corners, clipped to the image; ``x_min <= x_max`` and ``y_min <= y_max``.
    """
    if width_px < 1 or height_px < 1:
        raise ValueError(f"width_px={width_px!r}, height_px={height_px!r}: both must be >= 1")
    b = np.asarray(boxes_yxyx, dtype=np.float64).reshape(-1, 4).clip(0.0, 1.0)
    y0, x0, y1, x1 = b.T
    out = np.stack([np.minimum(x0, x1) * width_px, np.minimum(y0, y1) * height_px,
                    np.maximum(x0, x1) * width_px, np.maximum(y0, y1) * height_px], axis=1)
    return out


def decode_outputs(outputs: dict, width_px: int, height_px: int, min_score: float = 0.0,
                   class_id: int = COCO_PERSON_ID) -> list[Box2D]:
    """Boxes of class ``class_id`` from one run's outputs, in the image's pixels, highest score first.

    Parameters
    ----------
    outputs : dict
        Output name (:data:`OUTPUT_NAMES`) → array, batch 1.
    width_px, height_px : int
        Size of the original image.
    min_score : float
        Keep boxes with a score at or above this, in [0, 1].
    class_id : int
        COCO category id to keep (default: person).

    Returns
    -------
    list of Box2D
    """
    if not 0.0 <= min_score <= 1.0:
        raise ValueError(f"min_score={min_score!r}: allowed range [0, 1]")
    try:
        num, scores, boxes, classes = (np.asarray(outputs[name]) for name in OUTPUT_NAMES)
    except KeyError as err:
        raise ValueError(f"outputs: missing {err.args[0]!r}; expected {list(OUTPUT_NAMES)}") from None
    n = int(np.asarray(num).reshape(-1)[0])
    scores = scores.reshape(-1)
    classes = classes.reshape(-1)
    boxes = boxes.reshape(-1, 4)
    n = max(0, min(n, scores.shape[0], classes.shape[0], boxes.shape[0]))
    keep = [i for i in range(n) if int(round(float(classes[i]))) == class_id
            and np.isfinite(scores[i]) and scores[i] >= min_score and np.isfinite(boxes[i]).all()]
    if not keep:
        return []
    px = boxes_to_pixels(boxes[keep], width_px, height_px)
    found = [Box2D(*px[j], float(min(max(scores[i], 0.0), 1.0))) for j, i in enumerate(keep)]
    return sorted(found, key=lambda b: -b.score)


class SsdliteDetector:
    """The COCO SSDLite-MobileNetV2 ONNX graph on onnxruntime's CPU provider, person class only.

    Parameters
    ----------
    onnx_path : str or Path
        The ONNX file (a TensorFlow Object Detection API export: :data:`INPUT_NAME`, :data:`OUTPUT_NAMES`).
    expected_sha256 : str, optional
        When given, the file's sha256 must equal it (e.g. :data:`SSDLITE_SHA256` for the shipped file).
    threads : int
        onnxruntime intra-op threads (default 2: this machine's cores).
    min_score : float
        Person boxes below this score are dropped, in [0, 1] (default 0: all of the graph's up to
        100 boxes; callers threshold).

    Attributes
    ----------
    name : str
        Backend and file, for logs.
    window_px : int
        Side to which :func:`perception.detection.realism.window_score` resizes a window (:data:`INPUT_PX`).
    path : Path
    sha256 : str
        The file's sha256.

    Raises
    ------
    WeightsError
        Missing, empty or corrupt file; a sha256 other than ``expected_sha256``; a graph without the
        Object Detection API's input and outputs.

    Notes
    -----
    Deterministic: a fixed thread count, sequential execution and onnxruntime's deterministic compute
    give the same scores for the same image on a machine.
    """

    def __init__(self, onnx_path, expected_sha256: str | None = None, threads: int = 2,
                 min_score: float = 0.0) -> None:
        if not isinstance(onnx_path, (str, os.PathLike)):
            raise TypeError(f"onnx_path: expected str or os.PathLike, got {type(onnx_path).__name__}")
        if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 1024:
            raise ValueError(f"threads={threads!r}: allowed integer range [1, 1024]")
        if not 0.0 <= min_score <= 1.0:
            raise ValueError(f"min_score={min_score!r}: allowed range [0, 1]")
        p = Path(onnx_path).expanduser().resolve()
        if not p.exists():
            raise WeightsError(f"{p}: SSDLite weights file does not exist (the shipped one is "
                               "assets/weights/ssdlite_mobilenet_v2_coco.onnx)")
        if not p.is_file():
            raise WeightsError(f"{p}: not a regular file")
        if p.stat().st_size == 0:
            raise WeightsError(f"{p}: weights file is empty")
        self.path = p
        self.sha256 = file_sha256(p)
        if expected_sha256 is not None and self.sha256 != expected_sha256.lower():
            raise WeightsError(f"{p}: sha256 {self.sha256} differs from the expected {expected_sha256}; "
                               "the file is corrupt or not the shipped SSDLite model")
        self.name = f"ssdlite:{p.name}"
        self.window_px = INPUT_PX
        self.min_score = float(min_score)
        self.session = deterministic_session(p, threads)
        inputs = {i.name: i for i in self.session.get_inputs()}
        outputs = {o.name for o in self.session.get_outputs()}
        missing = [n for n in OUTPUT_NAMES if n not in outputs]
        inp = inputs.get(INPUT_NAME)
        if inp is None or len(inputs) != 1 or inp.type != "tensor(uint8)" or len(inp.shape) != 4 or missing:
            raise WeightsError(
                f"{p}: not a TensorFlow Object Detection API detector — expected one uint8 input "
                f"{INPUT_NAME!r} [1, H, W, 3] and outputs {list(OUTPUT_NAMES)}; got inputs "
                f"{[(i.name, i.type, i.shape) for i in inputs.values()]}, outputs {sorted(outputs)}")

    def detect(self, rgb: np.ndarray) -> list[Box2D]:
        """Person boxes in ``rgb``, highest score first.

        Parameters
        ----------
        rgb : (H, W, 3) uint8 array
            RGB image of any size; resized to :data:`INPUT_PX` × :data:`INPUT_PX` (bilinear).

        Returns
        -------
        list of Box2D
            In ``rgb``'s pixels, scores ≥ ``min_score``.
        """
        _check_image(rgb)
        h, w = rgb.shape[:2]
        blob = cv2.resize(np.ascontiguousarray(rgb), (INPUT_PX, INPUT_PX), interpolation=cv2.INTER_LINEAR)[None]
        outs = self.session.run(list(OUTPUT_NAMES), {INPUT_NAME: blob})
        return decode_outputs(dict(zip(OUTPUT_NAMES, outs)), w, h, self.min_score)

    def __repr__(self) -> str:
        return f"SsdliteDetector(name={self.name!r}, min_score={self.min_score})"


def is_tf_detection_onnx(path) -> bool:
    """Whether an ONNX file has the Object Detection API's interface (uint8 :data:`INPUT_NAME` and the
    four detection outputs) — to tell an SSD export from a YOLO one. False for unreadable files."""
    try:
        import onnx
        model = onnx.load(str(path), load_external_data=False)
    except Exception:  # noqa: BLE001 - any unreadable file is simply "not one"
        return False
    inputs = [i.name for i in model.graph.input]
    outputs = {o.name for o in model.graph.output}
    return INPUT_NAME in inputs and all(n in outputs for n in OUTPUT_NAMES)


__all__ = ["INPUT_PX", "COCO_PERSON_ID", "SSDLITE_SHA256", "SsdliteDetector", "boxes_to_pixels", "decode_outputs",
           "file_sha256", "is_tf_detection_onnx"]
