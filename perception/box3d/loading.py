"""Open a 3D-box weights file of either family: the project's own network or skhadem/3D-BoundingBox's.

:func:`open_box3d` reads the file once (``torch.load(..., weights_only=True)``) and tells the formats apart
by content, not by file name:

* a dict with a ``format`` entry — the project's :class:`perception.box3d.estimator.Box3DEstimator` file
  (``"mkz-box3d/1"``; another tag is refused by its loader) → family ``twin-box3d``, class ``person``,
  input the network's crop size (e.g. 96×48);
* a dict with ``model_state_dict`` — a checkpoint of the repository's VGG19-bn ``Model``
  (:mod:`perception.box3d.kitti_vgg`) → family ``3d-boundingbox``, class ``pedestrian``, input 224×224;
* anything else → :class:`perception.errors.WeightsError` ("neither …").

The returned estimator has ``estimate(rgb, boxes_xyxy, camera) -> list[Box3D]``, ``crop_hw_px`` and
``info`` (a :class:`perception.model_info.ModelInfo` with role ``box3d`` and class index −1).
"""
from __future__ import annotations

from pathlib import Path

from perception.box3d.estimator import FORMAT_TAG, Box3DEstimator
from perception.box3d.kitti_vgg import KittiBox3DEstimator, read_torch_file
from perception.errors import WeightsError


def _describe(blob) -> str:
    if isinstance(blob, dict):
        keys = [str(k) for k in list(blob)[:5]]
        return f"a dict with keys {keys}" + (" …" if len(blob) > 5 else "")
    return f"a {type(blob).__name__}"


def open_box3d(path, **runtime) -> Box3DEstimator | KittiBox3DEstimator:
    """The 3D-box estimator of a weights file, whichever of the two families it is.

    Parameters
    ----------
    path : str or Path
        A project weights file (format ``"mkz-box3d/1"``) or a skhadem/3D-BoundingBox checkpoint (a dict
        with ``model_state_dict``).
    **runtime
        Run-time options passed to the estimator (``horizontal``, ``refine_iters``,
        ``truncation_margin_px``); default: the file's (project format) or the paper's (``"sides"``, one
        refinement, 2 px margin).

    Returns
    -------
    Box3DEstimator or KittiBox3DEstimator
        With ``.info`` set: ``role="box3d"``, ``path`` (absolute), ``sha256``, ``family``
        (``"twin-box3d"`` or ``"3d-boundingbox"``), ``input_hw_px`` (the crop size), ``class_name``
        (``"person"`` or ``"pedestrian"``), ``class_index=-1``.

    Raises
    ------
    WeightsError
        One line naming the file: missing, empty, corrupt or unreadable; neither format; or refused by the
        family's loader (wrong tag or class, missing / unexpected keys, shape mismatch, bins ≠ 2).
    """
    path = Path(path)
    blob = read_torch_file(path, "3D box weights")
    if isinstance(blob, dict) and "format" in blob:
        if blob.get("format") != FORMAT_TAG:
            raise WeightsError(f"3D box weights {path}: format tag {blob.get('format')!r}, expected {FORMAT_TAG!r}")
        del blob
        return Box3DEstimator.load(path, **runtime)
    if isinstance(blob, dict) and "model_state_dict" in blob:
        return KittiBox3DEstimator.from_checkpoint(blob, path, **runtime)
    raise WeightsError(f"3D box weights {path}: neither a project file (a dict with format {FORMAT_TAG!r}) nor a "
                       f"skhadem/3D-BoundingBox checkpoint (a dict with 'model_state_dict'); got {_describe(blob)}")


__all__ = ["open_box3d"]
