"""A small triangle-mesh builder for visual-only scene dressing (street furniture, buildings, trees, cars).

Why merged meshes rather than one MuJoCo primitive per part: on the software renderer (Mesa llvmpipe)
every geom is one draw call with its own state changes, and MuJoCo tessellates primitives finely
(an ellipsoid is ≈ 900 triangles at the default quality). Measured here (``curve`` scene, 640×360):
100 extra box geoms cost ≈ 8–9 fps (≈ 35 µs each), the same 100 boxes merged into one mesh geom cost
nothing measurable. So dressing is built as a few mesh geoms of low-poly boxes, prisms and ellipsoids
whose detail comes from a texture atlas (:class:`UVRect` regions of one image).

Texture coordinates follow MuJoCo's 2-D mapping as the road uses it: ``u`` to the right, ``v`` down from
the top row of the image (v = 0 is the image's first row).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class UVRect:
    """A rectangle of a texture atlas, in texture coordinates (0–1; ``v0`` is the top row)."""

    u0: float
    v0: float
    u1: float
    v1: float

    def at(self, fu: float, fv: float) -> tuple[float, float]:
        """Texture coordinate of the point ``fu`` across (0 left, 1 right) and ``fv`` down (0 top) the rect."""
        return self.u0 + fu * (self.u1 - self.u0), self.v0 + fv * (self.v1 - self.v0)

    def sub(self, fu0: float, fv0: float, fu1: float, fv1: float) -> "UVRect":
        """The part of this rect from fractions (fu0, fv0) to (fu1, fv1)."""
        a, b = self.at(fu0, fv0), self.at(fu1, fv1)
        return UVRect(a[0], a[1], b[0], b[1])


WHOLE = UVRect(0.0, 0.0, 1.0, 1.0)
"""The whole texture."""


def rot_z(yaw_rad: float) -> np.ndarray:
    """Rotation matrix about +z by ``yaw_rad``."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _frame(axis) -> np.ndarray:
    """A rotation whose third column is the unit vector ``axis``."""
    z = np.asarray(axis, float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


# corners (unit half sizes) of each box face, counter-clockwise seen from outside, starting bottom-left
_BOX_CORNERS = {
    "X": ((1, -1, -1), (1, 1, -1), (1, 1, 1), (1, -1, 1)),
    "x": ((-1, 1, -1), (-1, -1, -1), (-1, -1, 1), (-1, 1, 1)),
    "Y": ((1, 1, -1), (-1, 1, -1), (-1, 1, 1), (1, 1, 1)),
    "y": ((-1, -1, -1), (1, -1, -1), (1, -1, 1), (-1, -1, 1)),
    "Z": ((-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)),
    "z": ((-1, 1, -1), (1, 1, -1), (1, -1, -1), (-1, -1, -1)),
}
_BOX_NORMALS = {"X": (1, 0, 0), "x": (-1, 0, 0), "Y": (0, 1, 0), "y": (0, -1, 0), "Z": (0, 0, 1), "z": (0, 0, -1)}


class MeshBuilder:
    """Accumulates triangles with per-vertex normals and texture coordinates (flat or smooth)."""

    def __init__(self) -> None:
        self._v: list[np.ndarray] = []
        self._n: list[np.ndarray] = []
        self._t: list[np.ndarray] = []
        self._f: list[np.ndarray] = []
        self._count = 0

    @property
    def n_vertices(self) -> int:
        return self._count

    @property
    def n_faces(self) -> int:
        return int(sum(len(f) for f in self._f))

    def add(self, verts, normals, uvs, faces) -> None:
        """Append raw vertices (N×3), normals (N×3), texture coordinates (N×2) and faces (M×3, local indices)."""
        verts = np.asarray(verts, float).reshape(-1, 3)
        normals = np.asarray(normals, float).reshape(-1, 3)
        norm = np.linalg.norm(normals, axis=1, keepdims=True)
        self._v.append(verts)
        self._n.append(normals / np.where(norm > 0, norm, 1.0))
        self._t.append(np.asarray(uvs, float).reshape(-1, 2))
        self._f.append(np.asarray(faces, np.int64).reshape(-1, 3) + self._count)
        self._count += len(verts)

    def quad(self, p0, p1, p2, p3, uv: UVRect = WHOLE) -> None:
        """A flat quad ``p0 p1 p2 p3`` counter-clockwise seen from its front; ``p0`` maps to the rect's
        bottom-left, ``p1`` bottom-right, ``p2`` top-right, ``p3`` top-left."""
        p = np.array([p0, p1, p2, p3], float)
        n = np.cross(p[1] - p[0], p[3] - p[0])
        if np.linalg.norm(n) < 1e-12:
            n = np.cross(p[2] - p[1], p[3] - p[1])
        t = [uv.at(0, 1), uv.at(1, 1), uv.at(1, 0), uv.at(0, 0)]
        self.add(p, np.tile(n, (4, 1)), t, [[0, 1, 2], [0, 2, 3]])

    def triangle(self, p0, p1, p2, uv: UVRect = WHOLE) -> None:
        """A flat triangle, counter-clockwise seen from its front (maps to the rect's bottom edge and top middle)."""
        p = np.array([p0, p1, p2], float)
        n = np.cross(p[1] - p[0], p[2] - p[0])
        self.add(p, np.tile(n, (3, 1)), [uv.at(0, 1), uv.at(1, 1), uv.at(0.5, 0)], [[0, 1, 2]])

    def box(self, centre, half, rot=None, uv=WHOLE, faces: str = "xXyYzZ") -> None:
        """An oriented box: ``half`` sizes along its local axes, rotated by ``rot`` (3×3) about ``centre``.

        ``uv`` is one :class:`UVRect` for every face, or a dict from face letter to rect: ``x``/``X`` the
        −x/+x faces, ``y``/``Y``, ``z``/``Z`` likewise; ``faces`` lists the faces to build (leave out
        hidden ones). Side faces are mapped upright (the rect's top at the face's top).
        """
        c = np.asarray(centre, float)
        r = np.eye(3) if rot is None else np.asarray(rot, float)
        h = np.asarray(half, float)
        loc = np.array([_BOX_CORNERS[f] for f in faces], float).reshape(-1, 3) * h
        verts = c + loc @ r.T
        norms = np.repeat(np.array([_BOX_NORMALS[f] for f in faces], float) @ r.T, 4, axis=0)
        uvs = []
        for f in faces:
            q = uv[f] if isinstance(uv, dict) else uv
            uvs += [(q.u0, q.v1), (q.u1, q.v1), (q.u1, q.v0), (q.u0, q.v0)]
        k = 4 * np.arange(len(faces))[:, None]
        tri = np.concatenate([k + [0, 1, 2], k + [0, 2, 3]])
        self.add(verts, norms, uvs, tri)

    def frustum(self, base, r_bottom_m: float, r_top_m: float, height_m: float, sides: int = 8,
                axis=(0.0, 0.0, 1.0), uv: UVRect = WHOLE, cap_uv: UVRect | None = None, caps: str = "top") -> None:
        """A ``sides``-gon frustum (prism when the radii are equal, cone when ``r_top_m`` is 0) standing on
        ``base`` along ``axis``; smooth side normals. ``caps``: "", "top", "bottom" or "both"."""
        frame = _frame(axis)
        b = np.asarray(base, float)
        a = np.linspace(0.0, 2.0 * math.pi, sides + 1)
        ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        slope = (r_bottom_m - r_top_m) / height_m if height_m else 0.0
        verts, norms, uvs = [], [], []
        for k in range(sides + 1):
            radial = frame @ ring[k]
            for r, h, fv in ((r_bottom_m, 0.0, 1.0), (r_top_m, height_m, 0.0)):
                verts.append(b + radial * r + frame[:, 2] * h)
                norms.append(radial + frame[:, 2] * slope)
                uvs.append(uv.at(k / sides, fv))
        k = np.arange(sides)
        faces = np.concatenate([np.stack([2 * k, 2 * k + 2, 2 * k + 3], 1), np.stack([2 * k, 2 * k + 3, 2 * k + 1], 1)])
        self.add(verts, norms, uvs, faces)
        cap = cap_uv or uv
        for which, r, h, sign in (("top", r_top_m, height_m, 1.0), ("bottom", r_bottom_m, 0.0, -1.0)):
            if caps not in (which, "both") or r <= 0.0:
                continue
            centre = b + frame[:, 2] * h
            pts = [centre] + [centre + frame @ ring[j] * r for j in range(sides)]
            t = [cap.at(0.5, 0.5)] + [cap.at(0.5 + 0.5 * ring[j, 0], 0.5 - 0.5 * ring[j, 1]) for j in range(sides)]
            j = np.arange(sides)
            fan = np.stack([np.zeros(sides, int), 1 + j, 1 + (j + 1) % sides], 1)
            if sign < 0:
                fan = fan[:, ::-1]
            self.add(pts, np.tile(frame[:, 2] * sign, (sides + 1, 1)), t, fan)

    def ellipsoid(self, centre, radii, rot=None, slices: int = 8, stacks: int = 6, uv: UVRect = WHOLE) -> None:
        """A low-poly ellipsoid (``slices`` around, ``stacks`` pole to pole) with smooth normals."""
        c = np.asarray(centre, float)
        r = np.eye(3) if rot is None else np.asarray(rot, float)
        rad = np.asarray(radii, float)
        th = np.linspace(0.0, math.pi, stacks + 1)
        ph = np.linspace(0.0, 2.0 * math.pi, slices + 1)
        T, P = np.meshgrid(th, ph, indexing="ij")
        unit = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1).reshape(-1, 3)
        verts = c + (unit * rad) @ r.T
        norms = (unit / rad) @ r.T
        uvs = np.stack([uv.u0 + P.ravel() / (2.0 * math.pi) * (uv.u1 - uv.u0),
                        uv.v0 + T.ravel() / math.pi * (uv.v1 - uv.v0)], axis=1)
        i, j = np.meshgrid(np.arange(stacks), np.arange(slices), indexing="ij")
        a = (i * (slices + 1) + j).ravel()
        b, cc, d = a + slices + 1, a + slices + 2, a + 1
        faces = np.concatenate([np.stack([a, b, cc], 1), np.stack([a, cc, d], 1)])
        self.add(verts, norms, uvs, faces)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(vertices N×3, normals N×3, texcoords N×2, faces M×3) of everything added."""
        if not self._v:
            raise ValueError("empty mesh")
        return (np.concatenate(self._v), np.concatenate(self._n), np.concatenate(self._t),
                np.concatenate(self._f))

    def add_asset(self, root, name: str) -> None:
        """Add the mesh to ``root`` as mesh asset ``name`` (binary, see :func:`add_mesh_asset`)."""
        add_mesh_asset(root, name, *self.arrays())

    def add_to(self, root, parent, name: str, material: str, group: int, **geom_attrs) -> None:
        """Add the mesh as asset ``name`` and a visual-only geom ``name`` (contype/conaffinity 0) to ``parent``."""
        self.add_asset(root, name)
        parent.add("geom", name=name, type="mesh", mesh=name, material=material, contype=0, conaffinity=0,
                   group=group, **geom_attrs)


def msh_bytes(verts, normals, texcoords, faces) -> bytes:
    """A mesh in MuJoCo's binary MSH format (int32 counts, float32 positions/normals/texcoords, int32
    faces); ``normals``/``texcoords`` may be None."""
    v = np.asarray(verts, np.float32).reshape(-1, 3)
    n = np.zeros((0, 3), np.float32) if normals is None else np.asarray(normals, np.float32).reshape(-1, 3)
    t = np.zeros((0, 2), np.float32) if texcoords is None else np.asarray(texcoords, np.float32).reshape(-1, 2)
    f = np.asarray(faces, np.int32).reshape(-1, 3)
    head = np.array([len(v), len(n), len(t), len(f)], np.int32)
    return head.tobytes() + v.tobytes() + n.tobytes() + t.tobytes() + f.tobytes()


def add_mesh_asset(root, name: str, verts, normals, texcoords, faces) -> None:
    """Add a mesh asset from arrays as a binary MSH file (written as XML numbers, a 10 000-vertex mesh
    took ≈ 0.2 s to serialise in ``dm_control``; the binary file takes milliseconds)."""
    from dm_control import mjcf
    root.asset.add("mesh", name=name, file=mjcf.Asset(msh_bytes(verts, normals, texcoords, faces), ".msh"),
                   inertia="shell")


def ear_clip(poly: np.ndarray) -> np.ndarray:
    """Triangles (K×3 vertex indices) of a simple polygon (N×2, counter-clockwise), by ear clipping."""
    pts = np.asarray(poly, float)
    idx = list(range(len(pts)))
    tris = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3 and guard < 10_000:
        guard += 1
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = pts[i0], pts[i1], pts[i2]
            if cross(a, b, c) <= 1e-12:
                continue                                   # reflex or degenerate corner
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = pts[j]
                if cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0:
                    inside = True
                    break
            if not inside:
                tris.append((i0, i1, i2))
                del idx[k]
                break
        else:
            raise ValueError("polygon could not be triangulated (not simple or not counter-clockwise)")
    tris.append(tuple(idx))
    return np.array(tris, np.int64)


__all__ = ["UVRect", "WHOLE", "MeshBuilder", "rot_z", "ear_clip", "msh_bytes", "add_mesh_asset"]
