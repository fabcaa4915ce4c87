"""``--detector PATH``: tell a weights file's family from its bytes and open the matching detector.

Families (:data:`FAMILIES`, the YOLO members of :data:`perception.model_info.DETECTOR_FAMILIES`):

``yolov5-repo``
    A checkpoint of the original ultralytics/yolov5 repository (releases 6.x–7.0, also 5.x ``Focus``/``SPP``
    models): a dict whose ``model`` holds a pickled ``models.yolo.Model`` / ``DetectionModel`` with the
    anchor-based ``Detect`` head. Run by :class:`~perception.detection.yolov5_repo.Yolov5RepoDetector`
    (torch, this package's own loader; the ``yolov5`` PyPI package is not needed).
``ultralytics``
    An ``ultralytics`` ``.pt`` whose model is ``ultralytics.nn.tasks.DetectionModel`` (YOLOv5u, YOLOv8,
    YOLO11 …; the shipped ``assets/weights/yolov5n_person.pt``). Run by
    :class:`~perception.detection.detector.UltralyticsDetector`.
``onnx-yolov5`` / ``onnx-ultralytics``
    An ONNX export whose first output is ``[1, N, 5 + nc]`` (the YOLOv5 repository's) or ``[1, 4 + nc, N]``
    (``ultralytics``'). Run by :class:`~perception.detection.detector.OnnxDetector` (onnxruntime).
``ssd-person``
    The shipped SSDLite person detector (``assets/weights/ssdlite_person.onnx``, metadata
    ``twin_family = ssd-person``) or a retrain of it. Run by
    :class:`~perception.detection.ssd_person.SsdPersonDetector` (onnxruntime).

:func:`sniff_family` decides from the file alone: for a PyTorch file it lists the pickle's global
references with :mod:`pickletools` (nothing is unpickled or imported,
:func:`~perception.detection.pickle_scan.pickle_globals`); for ONNX it opens an onnxruntime session and reads
the input / output signature and metadata. Every refusal is a one-line
:class:`~perception.errors.WeightsError` naming the file and what was expected.

:func:`open_detector` dispatches on the family and returns a detector with ``detect(rgb) -> list[Box2D]``
and ``info`` (:class:`~perception.model_info.ModelInfo`).

Default input size (``imgsz=None``): a fixed-shape ONNX model runs at its own shape; a dynamic ONNX model
at 416; a ``.pt`` (either family) at the size its checkpoint records as the training size (ultralytics
``train_args["imgsz"]``, the repository's ``opt["imgsz"]``) when that is a multiple of 32, else 416. The
``.pt`` backends letterbox "rect" (the long side to ``imgsz``, the short side padded to the next multiple of
the stride), so ``ModelInfo.input_hw_px`` of a ``.pt`` is the largest input, ``(imgsz, imgsz)``.
"""
from __future__ import annotations

from pathlib import Path

from perception.errors import WeightsError
from perception.detection.detector import (DEFAULT_IMGSZ, PersonDetector, _check_torch_file, _parse_names,
                                           existing_file)
from perception.detection.pickle_scan import (is_data_global, is_torchscript, pickle_globals, ultralytics_task,
                                              yolov5_kind, yolov5_refusal)
from perception.detection.yolo_decode import LAYOUT_YOLOV5, detect_layout
from perception.threads import thread_budget

FAMILIES = ("yolov5-repo", "ultralytics", "onnx-yolov5", "onnx-ultralytics", "ssd-person")
"""The weights families :func:`sniff_family` tells apart."""
FAMILY_BACKENDS = {"yolov5-repo": ("auto", "torch"), "ultralytics": ("auto", "ultralytics"),
                   "ssd-person": ("auto", "onnxruntime"),
                   "onnx-yolov5": ("auto", "onnxruntime"), "onnx-ultralytics": ("auto", "onnxruntime", "ultralytics")}
"""Backends each family runs on; ``"auto"`` is the first other one."""
BACKENDS = ("auto", "torch", "ultralytics", "onnxruntime")
_SSDLITE_HINT = "use --detector coco-ssdlite for it"
_EXPECTED = ("expected a YOLO detector: a YOLOv5-repository or ultralytics .pt checkpoint, or an ONNX export "
             "with output [1, N, 5 + nc] or [1, 4 + nc, N]")


def _one_line(e: BaseException, limit: int = 200) -> str:
    return f"{type(e).__name__}: {' '.join(str(e).split())[:limit]}"


def _sniff_torch(p: Path) -> str:
    with open(p, "rb") as f:
        zipped = f.read(2) == b"PK"
    if zipped:
        _check_torch_file(p)  # structure and CRCs: truncated / damaged archives stop here
        if is_torchscript(p):
            raise WeightsError(f"{p}: a TorchScript archive (torch.jit.save), not a checkpoint; {_EXPECTED}")
    globs = pickle_globals(p)
    task = ultralytics_task(globs)
    if task is not None:
        if task == "detect":
            return "ultralytics"
        if task == "unknown":
            raise WeightsError(f"{p}: an ultralytics file without ultralytics.nn.tasks.DetectionModel; "
                               f"expected an ultralytics detection checkpoint")
        raise WeightsError(f"{p}: an ultralytics {task!r} model, not a detection model; expected "
                           "ultralytics.nn.tasks.DetectionModel (YOLOv5u / YOLOv8 / YOLO11 detect)")
    if any(m == "models" or m.startswith("models.") for m, _ in globs):
        kinds = {g: yolov5_kind(*g) for g in globs}
        for want in ("task:", "unsupported", "foreign"):
            bad = sorted(g for g, k in kinds.items() if k.startswith(want))
            if bad:
                raise WeightsError(yolov5_refusal(p, *bad[0]))
        names = {n for m, n in globs if m == "models.yolo"}
        if not names & {"Model", "DetectionModel"} or "Detect" not in names:
            raise WeightsError(f"{p}: YOLOv5-repository classes without a detection model "
                               f"(models.yolo.Model / DetectionModel with Detect); found {sorted(names)}")
        return "yolov5-repo"
    if all(is_data_global(m, n) for m, n in globs):
        raise WeightsError(f"{p}: a bare state_dict / tensors only (no pickled model); {_EXPECTED} — load the "
                           "state_dict into its model and save that model's checkpoint")
    foreign = sorted(f"{m}.{n}" for m, n in globs if not is_data_global(m, n) and not m.startswith("torch.nn."))
    what = ", ".join(foreign[:3]) if foreign else "only torch.nn layers"
    raise WeightsError(f"{p}: a PyTorch file of another family (pickles {what}); {_EXPECTED}")


def _ort_session(p: Path, threads: int | None = None):
    import onnxruntime as ort
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    opts.intra_op_num_threads = thread_budget() if threads is None else threads
    try:
        return ort.InferenceSession(str(p), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # InvalidProtobuf, Fail, InvalidGraph …
        raise WeightsError(f"{p}: corrupt or not a weights file — neither a PyTorch checkpoint (zip / pickle) "
                           f"nor a readable ONNX model ({_one_line(e)})") from e


def _is_ssdlite(inputs, outputs) -> bool:
    from perception.detection.ssdlite import INPUT_NAME, OUTPUT_NAMES
    return [i.name for i in inputs] == [INPUT_NAME] or set(OUTPUT_NAMES) <= {o.name for o in outputs}


def _sniff_onnx(p: Path) -> str:
    sess = _ort_session(p)
    inputs, outputs = sess.get_inputs(), sess.get_outputs()
    if _is_ssdlite(inputs, outputs):
        raise WeightsError(f"{p}: the COCO SSDLite-MobileNetV2 (TensorFlow Object Detection API export, NMS "
                           f"inside), not a YOLO detector; {_SSDLITE_HINT}")
    meta = sess.get_modelmeta().custom_metadata_map or {}
    from perception.detection.ssd_person import FAMILY as SSD_PERSON
    if meta.get("twin_family") == SSD_PERSON:
        return SSD_PERSON
    if str(meta.get("end2end", "")).strip().lower() == "true":
        raise WeightsError(f"{p}: an end-to-end export (NMS inside the model); export with the raw head "
                           "(ultralytics nms=False / end2end=False)")
    sig = f"inputs {[(i.name, i.shape) for i in inputs]}, outputs {[(o.name, o.shape) for o in outputs]}"
    ishape = inputs[0].shape if len(inputs) == 1 else []
    image_input = (len(ishape) == 4 and inputs[0].type in ("tensor(float)", "tensor(float16)")
                   and (not isinstance(ishape[0], int) or ishape[0] == 1)
                   and (not isinstance(ishape[1], int) or ishape[1] == 3))
    if not image_input:
        raise WeightsError(f"{p}: not a YOLO detector's layout ({sig}); expected one float image input "
                           "[1, 3, H, W]")
    shape = outputs[0].shape if outputs else []
    if len(shape) != 3:
        raise WeightsError(f"{p}: not a YOLO detector's layout — first output has {len(shape)} dims ({sig}); "
                           "expected [1, N, 5 + nc] or [1, 4 + nc, N]")
    names = _parse_names(meta["names"], p) if "names" in meta else None
    nc = None if names is None else max(names) + 1
    a, b = (v if isinstance(v, int) and v > 0 else None for v in shape[1:])
    try:
        if a is not None and b is not None:
            layout = detect_layout((1, a, b), nc)
        elif b is not None:  # [1, N?, 5 + nc]: only the channel axis is fixed
            layout = detect_layout((1, 10 ** 7, b), nc)
        elif a is not None:
            layout = detect_layout((1, a, 10 ** 7), nc)
        else:  # both dynamic: run it once (OnnxDetector settles the layout with the same probe)
            return "probe"
    except ValueError as e:
        raise WeightsError(f"{p}: not a YOLO detector's layout — {e}") from e
    return "onnx-yolov5" if layout == LAYOUT_YOLOV5 else "onnx-ultralytics"


def sniff_family(path) -> str:
    """The weights family of a file, from its bytes (no pickle is executed).

    Parameters
    ----------
    path : str or Path
        A PyTorch checkpoint or an ONNX model (the suffix does not matter).

    Returns
    -------
    str
        One of :data:`FAMILIES`.

    Raises
    ------
    WeightsError
        One line naming the file and what was expected: missing, not a file, empty; corrupt (neither a zip
        archive, a pickle nor an ONNX protobuf; a truncated or damaged archive; a malformed pickle); wrong
        family (a bare ``state_dict``, a TorchScript archive, another task's model, an unsupported YOLOv5
        block, another model's pickle, the COCO SSDLite ONNX); wrong layout (an ONNX input / output no YOLO
        detector has).
    """
    p = existing_file(path)
    with open(p, "rb") as f:
        head = f.read(2)
    if head == b"PK" or head[:1] == b"\x80":
        return _sniff_torch(p)
    family = _sniff_onnx(p)
    if family == "probe":
        from perception.detection.detector import OnnxDetector
        try:
            return OnnxDetector(p, detector_class=0, threads=1).family
        except WeightsError:
            raise
        except Exception as e:
            raise WeightsError(f"{p}: not a YOLO detector's layout ({_one_line(e)})") from e
    return family


def open_detector(path, detector_class=None, conf: float = 0.25, iou: float = 0.45, imgsz=None,
                  backend: str = "auto", threads: int | None = None) -> PersonDetector:
    """Open a YOLO detector of any supported family (``--detector PATH``).

    Parameters
    ----------
    path : str or Path
        The weights file (:func:`sniff_family` tells its family).
    detector_class : str or int, optional
        The class to treat as pedestrian: a name (case-insensitive) or an index (an int or a str of
        digits). Default: the class named "person"; else a one-class model's single class; else, for an
        ONNX without names and 80 outputs, COCO index 0.
    conf, iou : float
        Score and NMS IoU thresholds in [0, 1].
    imgsz : int or (height, width), optional
        Network input size; None: the model's own (module docstring). The ``ultralytics`` backend takes
        an int only.
    backend : {"auto", "torch", "ultralytics", "onnxruntime"}
        ``"auto"``: ``yolov5-repo`` → torch (:class:`~perception.detection.yolov5_repo.Yolov5RepoDetector`),
        ``ultralytics`` → ultralytics, ONNX → onnxruntime. An ``onnx-ultralytics`` file also runs on
        ``"ultralytics"``; other combinations are refused.
    threads : int, optional
        onnxruntime intra-op threads; for the torch backends ``torch.set_num_threads`` (process-wide).
        Default: onnxruntime all cores, torch unchanged.

    Returns
    -------
    PersonDetector
        ``detect(rgb) -> list[Box2D]`` (RGB uint8 in, original-image pixel boxes out, highest score
        first) and ``info`` (:class:`~perception.model_info.ModelInfo`, role "detector").

    Raises
    ------
    WeightsError
        See :func:`sniff_family`; also no such class (the message lists the file's classes or the index
        range).
    ValueError
        Unknown backend, or one the family does not run on; bad thresholds / sizes.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: allowed {list(BACKENDS)}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 1024):
        raise ValueError(f"threads={threads!r}: allowed integer range [1, 1024]")
    family = sniff_family(path)
    allowed = FAMILY_BACKENDS[family]
    if backend not in allowed:
        raise ValueError(f"backend={backend!r}: a {family!r} file runs on {list(allowed)}")
    p = existing_file(path)
    if family == "ssd-person":
        from perception.detection.ssd_person import SsdPersonDetector
        det = SsdPersonDetector(p, conf=conf, iou=iou, threads=threads)
        if detector_class is not None and str(detector_class).strip().lower() not in ("0", "person"):
            raise WeightsError(f"{p}: no class {detector_class!r}; its only class is 0 'person'")
        if imgsz is not None and tuple(det.input_hw) != ((imgsz, imgsz) if isinstance(imgsz, int) else tuple(imgsz)):
            raise ValueError(f"imgsz={imgsz!r}: this model's input is fixed at {det.input_hw[0]}x{det.input_hw[1]}")
        return det
    if family == "yolov5-repo":
        from perception.detection.yolov5_repo import Yolov5RepoDetector
        det = Yolov5RepoDetector(p, imgsz=imgsz, conf=conf, iou=iou, detector_class=detector_class, threads=threads)
    elif family == "ultralytics" or backend == "ultralytics":
        if threads is not None:
            import torch
            torch.set_num_threads(threads)
        from perception.detection.detector import UltralyticsDetector
        det = UltralyticsDetector(p, imgsz=imgsz, conf=conf, iou=iou, detector_class=detector_class)
    else:
        from perception.detection.detector import OnnxDetector
        det = OnnxDetector(p, imgsz=imgsz, conf=conf, iou=iou, threads=threads, detector_class=detector_class)
        if det.family != family:  # the run disagrees with the declared shapes
            raise WeightsError(f"{p}: declared output shape says {family!r} but the model's output is "
                               f"{det.family!r}'s")
    return det


__all__ = ["BACKENDS", "DEFAULT_IMGSZ", "FAMILIES", "FAMILY_BACKENDS", "open_detector", "sniff_family"]
