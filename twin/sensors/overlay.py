"""Annotated camera frames (eval samples, braking videos): true box, detections, text lines."""
from __future__ import annotations

import numpy as np

RED, GREEN, WHITE = (0, 0, 255), (0, 200, 0), (255, 255, 255)
"""BGR colours: detections, the true visible box, text."""


def annotate_frame(rgb: np.ndarray, gt_box, observations, lines: tuple[str, ...] = ()) -> np.ndarray:
    """BGR copy of an RGB frame: the true box (green), each detection (red) with its score and fused
    range, and ``lines`` of text at the top left."""
    import cv2
    img = np.ascontiguousarray(rgb[:, :, ::-1])
    if gt_box is not None:
        cv2.rectangle(img, (int(gt_box[0]), int(gt_box[1])), (int(gt_box[2]), int(gt_box[3])), GREEN, 1)
    for o in observations:
        x1, y1, x2, y2 = (int(round(v)) for v in o.box.xyxy)
        cv2.rectangle(img, (x1, y1), (x2, y2), RED, 1)
        label = f"{o.box.score:.2f} {o.fused.range_m:.1f} m" if o.fused.valid else f"{o.box.score:.2f}"
        cv2.putText(img, label, (x1, max(10, y1 - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, RED, 1)
    for k, text in enumerate(lines):
        cv2.putText(img, text, (8, 18 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.5, WHITE, 1)
    return img
