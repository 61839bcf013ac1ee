"""The dihedral image transforms (90-degree rotations, flips) as valid re-renderings, pure numpy.

A transform g acts on centred image coordinates (x right, y down) by a 2x2 matrix M; camera-space
vectors (Ps, Ns) turn by M3 = blockdiag(M, 1), so that Ps projects through the new K to its own
pixel, Ns stays the normal of the surface Ps describes, Ns . Ps keeps its sign and camera space
stays OpenCV and right-handed. The new camera-to-world rotation is A R M3^T, with
- A = identity for rotations: the camera rolls; world-space vectors (Nw, Cw) stay;
- A = diag(-1, 1, 1) for flips (det M = -1): the world is mirrored about its plane x = 0 (up stays
  +Y) and the camera with it; world-space vectors flip their x, exactly, so that a flip applied
  twice gives back the same bytes.
Motion F turns its direction by M (back into [0, pi)) and keeps its length.
"""

from __future__ import annotations

import numpy as np

from dsgen.schema import ATTRIBUTES, REFERENCES, STDERR
from dsgen.storage import exr

# name -> (quarter turns counter-clockwise after an optional left-right flip)
TRANSFORMS: dict[str, tuple[int, bool]] = {
    "id": (0, False),
    "rot90": (1, False),
    "rot180": (2, False),
    "rot270": (3, False),
    "flip-h": (0, True),
    "flip-v": (2, True),
    "transpose": (1, True),
    "antitranspose": (3, True),
}
PAPER_SIX = ("id", "rot90", "rot180", "rot270", "flip-h", "flip-v")
ALL_EIGHT = tuple(TRANSFORMS)

STDERR_BY_NAME = {b.name: b for b in STDERR.values()}
"""The reference's standard-error layer by buffer name (its frame: a scalar or colour)."""

_ROT = np.array([[0, 1], [-1, 0]])  # one counter-clockwise quarter turn of the picture
_FLIP = np.array([[-1, 0], [0, 1]])


def matrix(name: str) -> np.ndarray:
    """(2, 2) int matrix M of transform `name` on centred (x right, y down) image coordinates."""
    if name not in TRANSFORMS:
        raise ValueError(f"unknown transform {name!r}; known: {', '.join(TRANSFORMS)}")
    k, flip = TRANSFORMS[name]
    return np.linalg.matrix_power(_ROT, k) @ (_FLIP if flip else np.eye(2, dtype=int))


def compose(a: str, b: str) -> str:
    """The transform doing `a` first, then `b`."""
    m = matrix(b) @ matrix(a)
    return next(n for n in TRANSFORMS if np.array_equal(matrix(n), m))


def inverse(name: str) -> str:
    return next(n for n in TRANSFORMS if compose(name, n) == "id")


def image(a: np.ndarray, name: str) -> np.ndarray:
    """The (H, W, ...) array `a` as the transformed picture shows it."""
    k, flip = TRANSFORMS[name]
    return np.ascontiguousarray(np.rot90(np.flip(a, axis=1) if flip else a, k))


def _m3(name: str) -> np.ndarray:
    m = np.eye(3)
    m[:2, :2] = matrix(name)
    return m


def signed_permutation(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """`v @ m.T` for a matrix of one +-1 per row: an exact reordering, no products, in v's dtype."""
    cols = np.abs(m).argmax(1)
    return v[..., cols] * m[np.arange(len(m)), cols].astype(v.dtype)


def camera_vectors(v: np.ndarray, name: str) -> np.ndarray:
    """(..., 3) camera-space vectors (Ps, Ns) of the transformed rendering."""
    return signed_permutation(v, _m3(name))


def world_mirror(name: str) -> np.ndarray:
    """(3, 3) map of world space: identity for rotations, the mirror x -> -x for flips."""
    return np.diag([float(round(np.linalg.det(matrix(name)))), 1.0, 1.0])


def motion(F: np.ndarray, name: str) -> np.ndarray:
    """(..., 2) polar motion (direction in [0, pi), length) of the transformed rendering."""
    m = np.stack([np.cos(F[..., 0]), np.sin(F[..., 0])], -1) @ matrix(name).T
    angle = np.mod(np.arctan2(m[..., 1], m[..., 0]), np.pi)
    # mod can round up to pi itself; no motion keeps direction 0.
    angle = np.where((angle >= np.pi) | (F[..., 1] == 0), 0.0, angle)
    return np.stack([angle, F[..., 1]], -1)


def camera(cam: dict, name: str) -> dict:
    """The camera json of the transformed rendering: pose (A R M3^T, A o), size and K."""
    to_world = np.array(cam["to_world"], float)
    A = world_mirror(name)
    new = to_world.copy()
    new[:3, :3] = A @ to_world[:3, :3] @ _m3(name).T
    new[:3, 3] = A @ to_world[:3, 3]
    k, _ = TRANSFORMS[name]
    width, height = (cam["height"], cam["width"]) if k % 2 else (cam["width"], cam["height"])
    K = np.array(cam["K"], float)
    K[0, 2], K[1, 2] = width / 2, height / 2
    return {**cam, "to_world": new.tolist(), "width": width, "height": height, "K": K.tolist()}


def transform_arrays(arrays: dict[str, np.ndarray], name: str) -> dict[str, np.ndarray]:
    """Buffers of a stored sample (schema names -> (H, W, C) float, as decoded from a shard) as
    transform `name` renders them, as a shard would store them: reorderings and sign flips of
    stored values are exact, and computed ones (motion) are rounded as `exr.encode` rounds."""
    A = world_mirror(name)
    out = {}
    for key, a in arrays.items():
        frame = (ATTRIBUTES.get(key) or REFERENCES.get(key) or STDERR_BY_NAME[key]).frame
        if frame == "camera" and a.shape[-1] == 3:
            a = camera_vectors(a, name)
        elif frame == "world" and a.shape[-1] == 3:
            a = signed_permutation(a, A)
        elif frame == "image":
            a = motion(a, name)
        out[key] = exr.as_stored(image(a, name)) if frame == "image" else image(a, name)
    return out


def transform(
    arrays: dict[str, np.ndarray], meta: dict, name: str
) -> tuple[dict[str, np.ndarray], dict]:
    """A base sample's buffers and json as transform `name` renders them.

    Transforming on the fly in a loader gives the same arrays as reading a baked augmented sample.
    """
    if meta.get("augmentation", {}).get("transform", "id") != "id":
        raise ValueError("only base samples are augmented; this one already is")
    new = dict(meta)
    new["camera"] = camera(meta["camera"], name)
    new["augmentation"] = {"transform": name, "world_mirror": world_mirror(name).tolist()}
    return transform_arrays(arrays, name), new
