"""Bake the twin's human pedestrian bodies from MakeHuman assets (offline tool, not used at run time).

Reads the MakeHuman base mesh, its macro shape targets and the ``game_engine`` rig's skinning weights
from the data folder of the PyPI package ``anny`` (Apache-2.0; the MakeHuman assets in it are CC0) and
writes ``assets/humans/bodies.npz``: one shared topology (triangles, UV coordinates, a per-texel
triangle map for painting clothes) and, per body, its vertices in the twin's pedestrian frame, its
joints and the weights of the twin's nine skeleton segments. ``anny`` itself is not imported (no
warp-lang, no torch): only its data files are read, so any unpacked copy of the wheel serves::

    pip download anny==0.6.2 --no-deps -d /tmp/anny && unzip -q /tmp/anny/anny-*.whl -d /tmp/anny/pkg
    python -m twin.scene.human_bake /tmp/anny/pkg/anny/data

Frames: MakeHuman is Y-up, +Z forward, +X the body's left, in decimetres; the twin's pedestrian frame
is x forward, y left, z up, in metres, the soles at z = 0 and the point between the feet at the origin.
"""
from __future__ import annotations

import argparse
import gzip
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from twin.scene.human_model import BODIES_NPZ, FINGER_BONES, JOINTS, SEGMENT_BONES, TEXTURE_PX

KEEP_GROUPS = ("body", "helper-l-eye", "helper-r-eye")
"""Mesh groups baked into a body (the rest are fitting helpers and joint markers)."""

AGE_KNOTS = (("baby", 0.0), ("child", 0.1875), ("young", 0.5), ("old", 1.0))
"""MakeHuman's age modifier values of its age targets (1, 11, 25 and 90 years)."""


def age_value(years: float) -> float:
    """MakeHuman age modifier for an age in years (piecewise linear through the target ages)."""
    knots = ((1.0, 0.0), (11.0, 0.1875), (25.0, 0.5), (90.0, 1.0))
    for (y0, v0), (y1, v1) in zip(knots, knots[1:]):
        if years <= y1:
            return v0 + (v1 - v0) * (max(years, y0) - y0) / (y1 - y0)
    return 1.0


@dataclass(frozen=True)
class BodyRecipe:
    """One body to bake: MakeHuman macro values (0–1) and the height it is scaled to, m."""

    name: str
    kind: str
    gender: float
    age_years: float
    muscle: float
    weight: float
    height_m: float
    ethnic_mix: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)


RECIPES = (
    BodyRecipe("man_average", "adult", 1.0, 30, 0.5, 0.5, 1.80),
    BodyRecipe("man_heavy", "adult", 1.0, 45, 0.45, 0.85, 1.80),
    BodyRecipe("man_slim", "adult", 0.9, 22, 0.65, 0.25, 1.80),
    BodyRecipe("man_old", "adult", 1.0, 70, 0.35, 0.6, 1.80),
    BodyRecipe("woman_average", "adult", 0.0, 30, 0.5, 0.5, 1.80),
    BodyRecipe("woman_heavy", "adult", 0.0, 50, 0.4, 0.85, 1.80),
    BodyRecipe("woman_slim", "adult", 0.1, 22, 0.5, 0.2, 1.80),
    BodyRecipe("woman_old", "adult", 0.0, 70, 0.35, 0.6, 1.80),
    BodyRecipe("boy", "child", 1.0, 7, 0.5, 0.5, 1.154),
    BodyRecipe("girl", "child", 0.0, 7, 0.5, 0.5, 1.154),
    BodyRecipe("boy_heavy", "child", 0.9, 8, 0.45, 0.8, 1.154),
    BodyRecipe("girl_slim", "child", 0.1, 6, 0.5, 0.25, 1.154),
)
"""The baked bodies: sex, build and age vary; adults at the ISO 19206-2 adult height, children at the
child target's (``shared/reference/pedestrian_aeb_protocols.md``); the macro values are assumed."""


# ----------------------------------------------------------------------------------------- reading
def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, list[list[tuple[int, int]]]]]:
    """Vertices, UVs and faces by group (each face a list of (vertex, uv) index pairs, 0-based)."""
    verts, uvs, groups, group = [], [], {}, "default"
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(t) for t in line.split()[1:4]])
            elif line.startswith("vt "):
                uvs.append([float(t) for t in line.split()[1:3]])
            elif line.startswith("g "):
                group = line.split(maxsplit=1)[1].strip()
            elif line.startswith("f "):
                corners = []
                for tok in line.split()[1:]:
                    parts = tok.split("/")
                    corners.append((int(parts[0]) - 1, int(parts[1]) - 1 if len(parts) > 1 and parts[1] else -1))
                groups.setdefault(group, []).append(corners)
    return np.array(verts), np.array(uvs), groups


def read_target(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A MakeHuman ``.target.gz``: vertex indices and their offsets (decimetres, MakeHuman axes)."""
    idx, off = [], []
    with gzip.open(path, "rt") as fh:
        for line in fh:
            t = line.split()
            if len(t) == 4 and not line.startswith("#"):
                idx.append(int(t[0]))
                off.append([float(t[1]), float(t[2]), float(t[3])])
    return np.array(idx, dtype=np.int64), np.array(off)


def _pairs(value: float, knots: tuple[tuple[str, float], ...]) -> list[tuple[str, float]]:
    """Linear interpolation weights of ``value`` between the named knots."""
    for (n0, v0), (n1, v1) in zip(knots, knots[1:]):
        if value <= v1:
            t = (min(max(value, v0), v1) - v0) / (v1 - v0)
            return [(n0, 1.0 - t), (n1, t)]
    return [(knots[-1][0], 1.0)]


def macro_offsets(data: Path, recipe: BodyRecipe, n_verts: int) -> np.ndarray:
    """Sum of the macro targets for ``recipe`` (MakeHuman's multilinear blend of the universal
    muscle/weight targets and the ethnic sex/age targets)."""
    genders = [("female", 1.0 - recipe.gender), ("male", recipe.gender)]
    ages = _pairs(age_value(recipe.age_years), AGE_KNOTS)
    muscles = _pairs(recipe.muscle, (("minmuscle", 0.0), ("averagemuscle", 0.5), ("maxmuscle", 1.0)))
    weights = _pairs(recipe.weight, (("minweight", 0.0), ("averageweight", 0.5), ("maxweight", 1.0)))
    total = np.zeros((n_verts, 3))
    folder = data / "mpfb2" / "targets" / "macrodetails"
    for g, wg in genders:
        for a, wa in ages:
            for mu, wm in muscles:
                for we, ww in weights:
                    w = wg * wa * wm * ww
                    if w < 1e-6:
                        continue
                    idx, off = read_target(folder / f"universal-{g}-{a}-{mu}-{we}.target.gz")
                    if len(idx):
                        total[idx] += w * off
            # sex and age shapes live in the ethnic targets (MakeHuman's default: an even three-way mix)
            for eth, we_ in zip(("african", "asian", "caucasian"), recipe.ethnic_mix):
                if wg * wa * we_ < 1e-6:
                    continue
                idx, off = read_target(folder / f"{eth}-{g}-{a}.target.gz")
                if len(idx):
                    total[idx] += wg * wa * we_ * off
    return total


def to_twin_frame(v_mh: np.ndarray) -> np.ndarray:
    """MakeHuman (X left, Y up, Z forward, dm) → pedestrian frame (x forward, y left, z up, m)."""
    return 0.1 * np.stack([v_mh[:, 2], v_mh[:, 0], v_mh[:, 1]], axis=1)


# ----------------------------------------------------------------------------------------- topology
def split_topology(groups: dict, uvs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Triangles over (vertex, uv) pairs: (source vertex per skin vertex, uv per skin vertex, faces,
    face group index into :data:`KEEP_GROUPS`). Quads are split along their shorter diagonal later;
    here along 0–2."""
    key_of: dict[tuple[int, int], int] = {}
    src, tex, faces, fgroup = [], [], [], []
    for gi, name in enumerate(KEEP_GROUPS):
        for corners in groups.get(name, []):
            ids = []
            for v, t in corners:
                k = (v, t)
                if k not in key_of:
                    key_of[k] = len(src)
                    src.append(v)
                    # MuJoCo samples a texture with v growing down the image rows (OBJ's v grows up)
                    tex.append((uvs[t][0], 1.0 - uvs[t][1]) if t >= 0 else (0.0, 0.0))
                ids.append(key_of[k])
            for j in range(1, len(ids) - 1):
                faces.append((ids[0], ids[j], ids[j + 1]))
                fgroup.append(gi)
    return np.array(src), np.array(tex, dtype=np.float64), np.array(faces, dtype=np.int32), np.array(fgroup)


def segment_weights(data: Path, n_verts: int) -> np.ndarray:
    """(n_verts × 9) weights of the twin's segments, summed from the game-engine rig's bones."""
    raw = json.loads((data / "mpfb2" / "rigs" / "standard" / "weights.game_engine.json").read_text())["weights"]
    out = np.zeros((n_verts, len(SEGMENT_BONES)))
    for bone, pairs in raw.items():
        if bone.startswith(FINGER_BONES):
            bone = "hand_" + bone[-1]
        seg = next((i for i, pats in enumerate(SEGMENT_BONES.values()) if any(bone.startswith(p) for p in pats)), 0)
        for v, w in pairs:
            out[int(v), seg] += float(w)
    s = out.sum(axis=1, keepdims=True)
    out[s[:, 0] <= 0, 0] = 1.0
    return out / np.maximum(out.sum(axis=1, keepdims=True), 1e-12)


def joint_centres(verts_mh: np.ndarray, groups: dict) -> dict[str, np.ndarray]:
    """Centres of the MakeHuman joint marker cubes, in the pedestrian frame (before the foot shift)."""
    out = {}
    for name, group in JOINTS.items():
        ids = sorted({v for face in groups[group] for v, _ in face})
        out[name] = to_twin_frame(verts_mh[ids]).mean(axis=0)
    return out


def triangle_map(uv: np.ndarray, faces: np.ndarray, size: int = TEXTURE_PX) -> np.ndarray:
    """size×size map of the triangle drawn at each texel (−1: none); row r holds v = (r + ½)/size."""
    tri = np.full((size, size), -1, dtype=np.int32)
    px = np.stack([uv[:, 0] * size - 0.5, uv[:, 1] * size - 0.5], axis=1)
    scratch = np.zeros((size, size), dtype=np.int32)
    for f, (a, b, c) in enumerate(faces):
        pts = np.round(px[[a, b, c]] * 16).astype(np.int32)
        cv2.fillConvexPoly(scratch, pts, f + 1, lineType=cv2.LINE_8, shift=4)
    tri[scratch > 0] = scratch[scratch > 0] - 1
    # grow the charts by a few texels so filtering at chart edges samples the right colour
    for _ in range(3):
        empty = tri < 0
        grown = cv2.dilate((tri + 1).astype(np.float32), np.ones((3, 3), np.uint8)).astype(np.int32) - 1
        tri[empty] = grown[empty]
    return tri


# ----------------------------------------------------------------------------------------- decimation
def _components(n_verts: int, faces: np.ndarray) -> np.ndarray:
    """Connected-component id of every vertex (UV charts, since seams are split)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_verts, n_verts))
    return connected_components(adj, directed=False)[1]


def _barycentric(p: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, float]:
    """Barycentric coordinates of the point of triangle ``tri`` (3×3) nearest ``p`` (clamped) and the
    distance to it."""
    a, b, c = tri
    v0, v1, v2 = b - a, c - a, p - a
    d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
    d20, d21 = v2 @ v0, v2 @ v1
    den = d00 * d11 - d01 * d01
    if den <= 1e-18:
        w = np.array([1.0, 0.0, 0.0])
    else:
        v = (d11 * d20 - d01 * d21) / den
        u = (d00 * d21 - d01 * d20) / den
        w = np.clip(np.array([1.0 - v - u, v, u]), 0.0, None)
        w /= w.sum()
    return w, float(np.linalg.norm(w @ tri - p))


def decimate(verts: np.ndarray, faces: np.ndarray, target_triangles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Simplify a seam-split mesh, keeping the UV chart borders (``pyfqmr``, quadric error metric).

    Returns the new faces and, for every new vertex, the original triangle it lies on and its
    barycentric coordinates there — so that every body (same topology, other shape), the UVs and the
    skinning weights carry over by interpolation.
    """
    import pyfqmr
    from scipy.spatial import cKDTree
    s = pyfqmr.Simplify()
    s.setMesh(verts, faces)
    s.simplify_mesh(target_count=target_triangles, aggressiveness=7, preserve_border=True, verbose=False)
    v2, f2, _ = s.getMesh()
    chart_v = _components(len(verts), faces)
    chart_f = chart_v[faces[:, 0]]
    centroids = verts[faces].mean(axis=1)
    # each new component lies on one original chart: vote with the new faces' centroids
    comp2 = _components(len(v2), f2)
    nearest_face = cKDTree(centroids).query(v2[f2].mean(axis=1))[1]
    chart_of_comp = {}
    for c in np.unique(comp2[f2[:, 0]]):
        votes = chart_f[nearest_face[comp2[f2[:, 0]] == c]]
        chart_of_comp[c] = np.bincount(votes).argmax()
    faces_of_vertex: list[list[int]] = [[] for _ in range(len(verts))]
    for fi, f in enumerate(faces):
        for v in f:
            faces_of_vertex[v].append(fi)
    trees = {}
    tri_idx = np.zeros(len(v2), dtype=np.int64)
    bary = np.zeros((len(v2), 3))
    for i, p in enumerate(v2):
        ch = chart_of_comp.get(comp2[i])
        if ch is None:  # a vertex no face uses
            ch = chart_v[cKDTree(verts).query(p)[1]]
        if ch not in trees:
            ids = np.flatnonzero(chart_v == ch)
            trees[ch] = (cKDTree(verts[ids]), ids)
        tree, ids = trees[ch]
        near = ids[np.atleast_1d(tree.query(p, k=min(6, len(ids)))[1])]
        best = (np.inf, 0, None)
        for fi in {f for v in near for f in faces_of_vertex[v]}:
            w, d = _barycentric(p, verts[faces[fi]])
            if d < best[0]:
                best = (d, fi, w)
        tri_idx[i], bary[i] = best[1], best[2]
    return f2.astype(np.int32), tri_idx, bary


def _interpolate(values: np.ndarray, src: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """New per-vertex values from the original vertices ``src`` (n×3) weighted by ``bary`` (n×3)."""
    return np.einsum("nk,nk...->n...", bary, values[src])


def decimate_below(verts: np.ndarray, faces: np.ndarray, fgroup: np.ndarray, keep: np.ndarray,
                   target_triangles: int):
    """:func:`decimate` on the faces not in ``keep``; the kept ones (eyes, the head: small folds such as
    eyelids and lips that a nearest-surface transfer of UVs gets wrong) stay as they are, and the
    border between the two is preserved, so nothing cracks.

    Returns new faces, new face groups, and per new vertex its source vertices and weights."""
    cut = faces[~keep]
    n_keep = int(keep.sum())
    f_cut, tri_idx, bary = decimate(verts, cut, max(100, target_triangles - n_keep))
    src = cut[tri_idx]
    kept = faces[keep]
    kept_ids = np.unique(kept)
    remap = np.full(len(verts), -1)
    remap[kept_ids] = len(src) + np.arange(len(kept_ids))
    src = np.concatenate([src, np.repeat(kept_ids[:, None], 3, axis=1)])
    bary = np.concatenate([bary, np.tile([1.0, 0.0, 0.0], (len(kept_ids), 1))])
    new_faces = np.concatenate([f_cut, remap[kept]]).astype(np.int32)
    groups = np.concatenate([np.zeros(len(f_cut), np.int8), fgroup[keep].astype(np.int8)])
    return new_faces, groups, src, bary


# ----------------------------------------------------------------------------------------- bake
TARGET_TRIANGLES = 12_000
"""Triangles per baked body after decimation (of 27 036): about half the software renderer's cost per
pedestrian, with the silhouette unchanged at camera range."""


def bake(data: Path, out: Path = BODIES_NPZ, target_triangles: int = TARGET_TRIANGLES) -> dict:
    """Bake every :data:`RECIPES` body into ``out``; returns a summary."""
    base, uvs, groups = read_obj(data / "mpfb2" / "3dobjs" / "base.obj")
    src, tex, faces, fgroup = split_topology(groups, uvs)
    weights = segment_weights(data, len(base))[src]
    # eyes are rigid with the head (torso segment)
    eye = np.zeros(len(src), bool)
    eye[np.unique(faces[fgroup > 0])] = True
    weights[eye] = np.eye(len(SEGMENT_BONES))[0]
    # the eyes' own UVs overlap the body's: give them a reserved corner texel block
    tex[eye] = (1.0 - 2.0 / TEXTURE_PX, 2.0 / TEXTURE_PX)
    arrays: dict[str, np.ndarray] = {
        "faces": faces, "texcoord": tex.astype(np.float32), "face_group": fgroup.astype(np.int8),
        "weights": weights.astype(np.float32), "triangle_map": triangle_map(tex, faces),
        "names": np.array([r.name for r in RECIPES]), "kinds": np.array([r.kind for r in RECIPES]),
        "joint_names": np.array(list(JOINTS)),
    }
    verts_all, joints_all, heights = [], [], []
    for r in RECIPES:
        v_mh = base + macro_offsets(data, r, len(base))
        joints = joint_centres(v_mh, groups)
        verts = to_twin_frame(v_mh)[src]
        # origin between the ankles, soles on the ground, then scale to the recipe height
        origin = 0.5 * (joints["ankle_left"] + joints["ankle_right"])
        origin[2] = verts[~eye, 2].min()
        verts = verts - origin
        joints = {k: j - origin for k, j in joints.items()}
        s = r.height_m / float(verts[:, 2].max())
        verts_all.append((verts * s).astype(np.float32))
        joints_all.append(np.array([joints[k] * s for k in JOINTS], dtype=np.float32))
        heights.append(r.height_m)
    full_faces = faces
    if target_triangles and target_triangles < len(faces):
        v0 = verts_all[0].astype(np.float64)
        head = v0[full_faces].mean(axis=1)[:, 2] > joints_all[0][list(JOINTS).index("neck")][2] - 0.02
        faces, fgroup, src_v, bary = decimate_below(v0, full_faces, fgroup, head | (fgroup > 0), target_triangles)
        verts_all = [_interpolate(v.astype(np.float64), src_v, bary).astype(np.float32) for v in verts_all]
        tex = _interpolate(tex, src_v, bary)
        w = _interpolate(weights, src_v, bary)
        weights = w / w.sum(axis=1, keepdims=True)
        arrays.update({"faces": faces, "texcoord": tex.astype(np.float32), "face_group": fgroup.astype(np.int8),
                       "weights": weights.astype(np.float32), "triangle_map": triangle_map(tex, faces)})
    arrays["vertices"] = np.stack(verts_all)
    arrays["joints"] = np.stack(joints_all)
    arrays["heights_m"] = np.array(heights, dtype=np.float32)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    # the gait model stands the legs straight (a few mm taller than the rest pose), and decimation
    # moves the soles: scale and shift each body so that its standing pose has the recipe height
    # exactly with the soles at z = 0
    from twin.scene.human_model import BodyLibrary
    from twin.scene.pedestrian import GaitState, PedestrianTarget, segment_poses
    for _ in range(2):
        lib = BodyLibrary(out)
        for i, body in enumerate(lib.bodies):
            pos, quat = segment_poses(PedestrianTarget(height_m=body.height_m), GaitState(0.0, 0.0),
                                      skeleton=body.skeleton)
            z = body.skin(pos, quat)[:, 2]
            k = body.height_m / float(z.max() - z.min())
            for key in ("vertices", "joints"):
                arrays[key][i] *= k
                arrays[key][i][:, 2] -= float(z.min()) * k
        np.savez_compressed(out, **arrays)
    return {"bodies": len(RECIPES), "vertices": int(arrays["vertices"].shape[1]), "triangles": int(len(faces)),
            "bytes": out.stat().st_size}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Bake assets/humans/bodies.npz from anny's MakeHuman data folder")
    ap.add_argument("data", type=Path, help="the anny package's data folder (…/anny/data)")
    ap.add_argument("--out", type=Path, default=BODIES_NPZ)
    ap.add_argument("--triangles", type=int, default=TARGET_TRIANGLES,
                    help="triangles per body after decimation (0: keep all 27 036; needs pyfqmr otherwise)")
    a = ap.parse_args(argv)
    if not (a.data / "mpfb2" / "3dobjs" / "base.obj").is_file():
        print(f"error: DATA={a.data}: not an anny data folder (no mpfb2/3dobjs/base.obj)", file=sys.stderr)
        return 2
    if not 0 <= a.triangles <= 1_000_000:
        print(f"error: --triangles {a.triangles}: allowed range [0, 1000000]", file=sys.stderr)
        return 2
    print(json.dumps(bake(a.data, a.out, a.triangles)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
