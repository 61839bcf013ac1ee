"""Smooth vertex normals with a crease angle (pure numpy): a vertex's normal at a face is the
corner-angle-weighted mean of the normals of the faces around that position within the crease
angle of this face, so curved parts shade smoothly and hard edges stay hard."""

from __future__ import annotations

import numpy as np

CREASE_DEG = 30.0
"""Default crease angle: faces meeting at more than this keep a hard edge (Blender's 30)."""


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) unit normals (counter-clockwise winding); zero for degenerate faces."""
    t = vertices[faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def corner_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) interior angle of each face at each of its corners, radians."""
    t = vertices[faces]
    out = np.empty(faces.shape)
    for k in range(3):
        a, b = t[:, (k + 1) % 3] - t[:, k], t[:, (k + 2) % 3] - t[:, k]
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        cos = np.einsum("ij,ij->i", a, b) / np.maximum(na * nb, 1e-300)
        out[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    return out


def weld(vertices: np.ndarray) -> np.ndarray:
    """Per vertex, an id shared by every vertex at the same position (to 1e-9 of the extent):
    files split vertices at UV seams, which must not split the normal."""
    extent = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 1.0
    q = np.round(vertices / max(extent * 1e-9, 1e-300)).astype(np.int64)
    return np.unique(q, axis=0, return_inverse=True)[1].ravel()


def corner_normals(vertices: np.ndarray, faces: np.ndarray, crease_deg: float) -> np.ndarray:
    """(F, 3, 3) unit shading normal of each face corner (see the module docstring)."""
    fn = face_normals(vertices, faces)
    weight = corner_angles(vertices, faces).ravel()
    position = weld(vertices)[faces.ravel()]  # (3F,) welded vertex of each corner
    face = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(position, kind="stable")
    ids = position[order]
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    sizes = np.diff(np.r_[starts, len(ids)])
    # Every ordered pair (c, d) of corners at one position: c gathers d's face normal.
    group_of = np.repeat(np.arange(len(sizes)), sizes)
    pair_count = sizes[group_of]
    c = np.repeat(order, pair_count)
    first = np.repeat(starts[group_of], pair_count)
    step = np.arange(len(c)) - np.repeat(np.cumsum(pair_count) - pair_count, pair_count)
    d = order[first + step]
    keep = np.einsum("ij,ij->i", fn[face[c]], fn[face[d]]) >= np.cos(np.radians(crease_deg))
    c, d = c[keep], d[keep]
    out = np.stack(
        [np.bincount(c, fn[face[d], k] * weight[d], minlength=len(face)) for k in range(3)], 1
    )
    length = np.linalg.norm(out, axis=1, keepdims=True)
    out = np.where(length > 0, out / np.maximum(length, 1e-300), fn[face])
    return out.reshape(-1, 3, 3)


def smooth(
    vertices: np.ndarray, faces: np.ndarray, crease_deg: float = CREASE_DEG
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(faces', normals (V', 3), source (V',)): the mesh re-indexed so that every vertex has one
    shading normal; a vertex whose corners get different normals (at a crease) is split, and
    `source` names the original vertex of each new one (for its position and UV)."""
    corners = corner_normals(vertices, faces, crease_deg).reshape(-1, 3)
    key = np.concatenate([faces.reshape(-1, 1), np.round(corners * 1e6)], 1).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    source = faces.ravel()[first]
    return inverse.reshape(-1, 3), corners[first], source


def is_flat(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray) -> bool:
    """Whether per-vertex `normals` of a mesh are its face normals at every corner (a mesh of
    hard edges only, such as a box, which stays flat shaded)."""
    fn = face_normals(vertices, faces)
    return bool(np.abs(normals[faces] - fn[:, None]).max() < 1e-6)
