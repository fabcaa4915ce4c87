"""Exact per-frame labels for every pedestrian in the camera's view (KITTI conventions).

For pedestrian i: ``bbox_visible`` (tight box of its visible pixels, from segmentation), ``bbox_full``
(box of its silhouette rendered alone, i.e. without occluders; clipped to the image),
``bbox_projected`` (projection of its 3D box, unclipped), ``truncation`` (share of the projected 3D box
outside the image), ``occlusion`` (share of its in-image silhouette hidden by other things),
``dimensions_hwl_m`` (the body mesh's extent in its standing pose), ``center_cam_m`` (box centre, OpenCV camera frame), ``location_cam_m`` (bottom
centre, KITTI's ``location``), ``rotation_y_rad`` (KITTI: heading about the camera's y axis, 0 = facing
the camera's +x), ``alpha_rad`` (observation angle ``rotation_y − atan2(x, z)``), ``distance_m``
(camera to box centre), ``depth_m`` (its z). Boxes are ``[x_min, y_min, x_max, y_max]`` in pixels with
pixel edges as bounds. Segmentation covers the skinned meshes (MuJoCo labels their pixels
``mjOBJ_SKIN`` with the skin's id), so visible and full boxes are exact for the mesh as rendered.
"""
from __future__ import annotations

import math

import numpy as np

from controllers.common import wrap_angle
from perception.camera_model import box_corners
from twin.actors import Pedestrians
from twin.sensors.camera import Camera


def _box_of(mask: np.ndarray) -> list[float] | None:
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    return [float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)]


def pedestrian_labels(camera: Camera, peds: Pedestrians, time_s: float, seg: np.ndarray | None = None,
                      full_silhouettes: bool = True) -> list[dict]:
    """Labels of the visible-or-in-front pedestrians at ``time_s`` (pedestrians must be posed already)."""
    if seg is None:
        seg = camera.render_segmentation()
    owner = peds.geom_owner[np.where(seg >= 0, seg, 0)]
    owner[seg < 0] = -1
    pos, rot = camera.pose_world()
    w_img, h_img = camera.width_px, camera.height_px
    cam = camera.model_in_car()
    labels = []
    for i in range(len(peds)):
        if not peds.visible[i]:
            continue
        st = peds.state(i, time_s)
        (h, w, l), (cx, cy) = peds.box_dims(i)
        ch, sh = math.cos(st.heading_rad), math.sin(st.heading_rad)
        bx, by = st.x_m + ch * cx - sh * cy, st.y_m + sh * cx + ch * cy
        centre_w = np.array([bx, by, peds.ground_height(st.x_m, st.y_m) + 0.5 * h])
        centre = (centre_w - pos) @ rot
        if centre[2] <= 0.1:
            continue
        heading_w = np.array([math.cos(st.heading_rad), math.sin(st.heading_rad), 0.0])
        hc = heading_w @ rot
        ry = math.atan2(-hc[2], hc[0])
        alpha = wrap_angle(ry - math.atan2(centre[0], centre[2]))
        corners = box_corners(centre, (h, w, l), ry)
        if np.any(corners[:, 2] <= 0.05):
            proj, truncation = None, 1.0
        else:
            uv = cam.project(corners)
            proj = [float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())]
            area = (proj[2] - proj[0]) * (proj[3] - proj[1])
            ix = max(0.0, min(proj[2], w_img) - max(proj[0], 0.0))
            iy = max(0.0, min(proj[3], h_img) - max(proj[1], 0.0))
            truncation = float(1.0 - ix * iy / area) if area > 0 else 1.0
        visible = owner == i
        n_visible = int(visible.sum())
        label = {
            "id": i, "class": "person", "kind": peds.specs[i].kind,
            "bbox_visible": _box_of(visible), "visible_pixels": n_visible,
            "bbox_projected": proj, "truncation": truncation,
            "dimensions_hwl_m": [h, w, l], "center_cam_m": centre.tolist(),
            "location_cam_m": (centre + np.array([0.0, 0.5 * h, 0.0])).tolist(),
            "rotation_y_rad": ry, "alpha_rad": alpha,
            "distance_m": float(np.linalg.norm(centre)), "depth_m": float(centre[2]),
            "speed_mps": st.speed_mps, "world_xy_m": [st.x_m, st.y_m],
        }
        if full_silhouettes:
            full = camera.render_isolated(i)
            n_full = int(full.sum())
            label["bbox_full"] = _box_of(full)
            label["full_pixels"] = n_full
            label["occlusion"] = float(1.0 - n_visible / n_full) if n_full else None
        labels.append(label)
    return labels
