"""Clothing, skin, hair and face painted over a body's UV layout.

Every texel of the :data:`~twin.scene.human_model.TEXTURE_PX`-square texture knows which triangle of
the body it lies on (the baked triangle map), hence that triangle's position on the body in its rest
pose and the skeleton segment it follows. Garments are rules on those positions — a top covers the
torso between the waist and the neckline and the arms to the sleeve length, trousers the pelvis and
legs down to the shoes, a skirt the pelvis and thighs to above the knee — so one rule set dresses every
body shape, and patterns (stripes, checks) are functions of the 3D position, seamless across UV seams.
All proportions below are fractions of the body height (assumed, chosen to look right).
"""
from __future__ import annotations

import functools
import cv2
import numpy as np

from twin.scene.appearance import Appearance
from twin.scene.human_model import TEXTURE_PX, Body


EYE_RGB = (0.28, 0.22, 0.19)
"""Colour of the eyeballs as seen from a few metres (iris and white blended; assumed)."""


@functools.lru_cache(maxsize=32)
def _texel_attributes(body: Body) -> dict[str, np.ndarray]:
    """Per texel: rest-pose position on the body (m, interpolated within its triangle), dominant
    segment, whether it is on an eye, and whether any triangle covers it."""
    lib = body.library
    tri = lib.triangle_map
    covered = tri >= 0
    t = np.where(covered, tri, 0)
    n = tri.shape[0]
    # barycentric coordinates of each texel centre in its triangle's UV corners (clamped for the
    # texels grown around the charts)
    uv = lib.texcoord.astype(np.float64)[lib.faces[t]] * n            # (H, W, 3, 2) texel units
    cols, rows = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    p = np.stack([cols, rows], axis=-1)
    a, b, c = uv[..., 0, :], uv[..., 1, :], uv[..., 2, :]
    v0, v1, v2 = b - a, c - a, p - a
    d00, d01, d11 = (v0 * v0).sum(-1), (v0 * v1).sum(-1), (v1 * v1).sum(-1)
    d20, d21 = (v2 * v0).sum(-1), (v2 * v1).sum(-1)
    den = np.where(np.abs(d00 * d11 - d01 * d01) > 1e-12, d00 * d11 - d01 * d01, 1.0)
    wb = (d11 * d20 - d01 * d21) / den
    wc = (d00 * d21 - d01 * d20) / den
    w = np.clip(np.stack([1.0 - wb - wc, wb, wc], axis=-1), 0.0, None)
    w /= np.maximum(w.sum(-1, keepdims=True), 1e-12)
    pos = np.einsum("hwk,hwkd->hwd", w, body.vertices[lib.faces[t]])
    seg = lib.weights[lib.faces].sum(axis=1).argmax(axis=1)   # (F,)
    # texels outside every chart copy their nearest chart texel, so mipmaps do not bleed across seams
    _, labels = cv2.distanceTransformWithLabels((~covered).astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    nearest = np.zeros(labels.max() + 1, dtype=np.int64)
    nearest[labels[covered]] = np.flatnonzero(covered.ravel())
    fill = nearest[labels]
    return {"pos": pos, "seg": seg[t], "eye": (lib.face_group[t] > 0) & covered, "covered": covered, "fill": fill}


def _rgb(c) -> np.ndarray:
    return np.asarray(c, dtype=np.float64)[:3]


def paint(body: Body, app: Appearance) -> np.ndarray:
    """The TEXTURE_PX × TEXTURE_PX × 3 uint8 texture of ``body`` dressed as ``app`` (deterministic)."""
    a = _texel_attributes(body)
    p, seg = a["pos"], a["seg"]
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    j = body.joints
    h = body.height_m
    ay = np.abs(y)
    torso, upper_arm = seg == 0, (seg == 1) | (seg == 2)
    forearm, thigh, shin = (seg == 3) | (seg == 4), (seg == 5) | (seg == 6), (seg == 7) | (seg == 8)
    hip_z = body.skeleton.hip_centre[2]
    neck_z = j["neck"][2]
    eye_z = 0.5 * (j["eye_left"][2] + j["eye_right"][2])
    eye_y = 0.5 * abs(j["eye_left"][1] - j["eye_right"][1])
    eye_x = 0.5 * (j["eye_left"][0] + j["eye_right"][0])
    head_x = j["head"][0]
    knee_z = 0.5 * (j["knee_left"][2] + j["knee_right"][2])
    ankle_z = body.skeleton.ankle_z_m
    rng = np.random.default_rng(app.pattern_seed)
    # a drawn appearance does not know its body: skirts go on female bodies only (trousers otherwise),
    # and a female body drawn bald gets long hair
    female = body.name.startswith(("woman", "girl"))
    bottom = app.bottom if (female or app.bottom != "skirt") else "trousers"
    hair_style = "long" if (female and app.hair_style == "bald") else app.hair_style

    img = np.empty(p.shape[:2] + (3,))
    img[:] = _rgb(app.skin)
    # ---- legs and pelvis
    waist_z = hip_z + 0.075 * h
    lower = (torso & (z < waist_z)) | thigh | shin
    if bottom == "trousers":
        img[lower] = _rgb(app.trousers)
    elif bottom == "shorts":
        img[lower & (z > hip_z - 0.55 * (hip_z - knee_z))] = _rgb(app.trousers)
    else:  # skirt to just above the knee; tights or bare legs below
        img[lower & (z > knee_z + 0.04 * h)] = _rgb(app.trousers)
        if app.tights:
            img[(thigh | shin) & (z <= knee_z + 0.04 * h)] = 0.35 * _rgb(app.trousers) + 0.05
    # ---- top: torso between waist and neckline, sleeves
    neckline = neck_z - (0.035 if app.sleeves == "short" else 0.02) * h
    top = torso & (z >= waist_z - 0.01 * h) & (z < neckline)
    sleeve_end = {"long": 0.97, "short": 0.35, "none": 0.0}[app.sleeves]
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        sh, el, wr = j[f"shoulder_{side}"], j[f"elbow_{side}"], j[f"wrist_{side}"]
        arm_len = np.linalg.norm(el - sh) + np.linalg.norm(wr - el)
        on_side = (sgn * y) > 0
        along = np.where(upper_arm | forearm, np.linalg.norm(p - sh, axis=-1), 0.0)
        top |= on_side & (upper_arm | forearm) & (along <= sleeve_end * arm_len)
        if app.sleeves == "none":
            top &= ~(on_side & (upper_arm | forearm))
    shirt = np.broadcast_to(_rgb(app.shirt), img.shape).copy()
    second = _rgb(app.pattern_rgb)
    s = app.pattern_scale_m
    if app.top_pattern == "stripes":
        band = (np.floor(z / s) % 2 == 1)
        shirt[band] = second
    elif app.top_pattern == "checks":
        band = (np.floor(z / s) + np.floor((y + 1.0) / s)) % 2 == 1
        shirt[band] = 0.6 * shirt[band] + 0.4 * second
    elif app.top_pattern == "jacket":  # open jacket over an inner shirt
        inner = torso & (ay < 0.035 * h) & (x > 0.0) & (z > hip_z + 0.10 * h)
        shirt[inner] = second
    elif app.top_pattern == "print":  # a block print on the chest
        chest = torso & (x > 0) & (ay < 0.07 * h) & (np.abs(z - (hip_z + 0.20 * h)) < 0.05 * h)
        shirt[chest] = second
    img[top] = shirt[top]
    # ---- shoes
    shoes = shin & (z < ankle_z + 0.025 * h)
    img[shoes] = _rgb(app.shoes)
    # ---- head: hair, eyebrows, lips, eyes
    head = torso & (z > neck_z)
    face_front = x > eye_x - 0.035 * h
    if hair_style != "bald":
        hairline = eye_z + 0.035 * h
        hair = head & ((z > hairline) | ((x < head_x - 0.005 * h) & (z > eye_z - 0.035 * h)))
        behind = x < head_x - 0.02 * h  # the back half of the head (not the eye sockets)
        hair |= head & behind & (z > eye_z - 0.01 * h)
        hair |= head & (ay > eye_y + 0.035 * h) & (z > eye_z + 0.005 * h)  # the sides, above the ears
        if hair_style == "long":
            hair |= (head | top) & (x < head_x - 0.02 * h) & (z > neck_z - 0.12 * h) & (ay < 0.09 * h)
        img[hair] = _rgb(app.hair)
    brow = (head & face_front & (np.abs(z - (eye_z + 0.012 * h)) < 0.0025 * h) & (np.abs(ay - eye_y) < 0.011 * h)
            & (ay > 0.005 * h))
    img[brow] = 0.6 * _rgb(app.hair)
    mouth_z = eye_z - 0.068 * h
    lips = head & face_front & (np.abs(z - mouth_z) < 0.0045 * h) & (ay < 0.018 * h) & (x > eye_x - 0.01 * h)
    img[lips] = _rgb(app.skin) * np.array([0.78, 0.55, 0.55])
    img[a["eye"]] = EYE_RGB
    # ---- fabric and skin grain (seeded), a little darkening towards the soles
    grain = rng.normal(0.0, app.grain, img.shape[:2])[..., None]
    img = img * (1.0 + grain)
    img *= (0.85 + 0.15 * np.clip(z / (0.5 * h), 0.0, 1.0))[..., None]
    flat = img.reshape(-1, 3)
    img = flat[a["fill"].ravel()].reshape(img.shape)
    img[:6, -6:] = EYE_RGB  # the eyeballs' reserved corner (see human_bake)
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)[:TEXTURE_PX, :TEXTURE_PX]
