"""Reusable mesh pieces for the procedural scene generators (+Y up, metres).

Every builder returns a closed, outward-wound `trimesh.Trimesh` in world space; `merge` turns a
list of parts into one named, cleaned object, which is what the generators hand back.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import trimesh
from trimesh import transformations as tf

Vec2 = tuple[float, float]
Vec3 = Sequence[float] | np.ndarray
Hole = tuple[float, float, float, float]
"""A wall opening: (offset of its centre from the wall's midpoint, width, bottom, top)."""

_UNIT_BOX = trimesh.creation.box()
_BOX_CORNER = (_UNIT_BOX.vertices > 0).astype(int)
_BOX_FACES = np.asarray(_UNIT_BOX.faces)
_Z_TO_Y = tf.rotation_matrix(-np.pi / 2, [1.0, 0.0, 0.0])


def finish(mesh: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """Drop zero-area faces and loose vertices, force float64 and attach the object name."""
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    mesh.vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    mesh.metadata = {"name": name}
    return mesh


def concatenate(meshes: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    """`trimesh.util.concatenate` of meshes, which is a mesh (trimesh types it as a Geometry)."""
    mesh = trimesh.util.concatenate(meshes)
    assert isinstance(mesh, trimesh.Trimesh)
    return mesh


def merge(parts: Sequence[trimesh.Trimesh], name: str) -> trimesh.Trimesh:
    """Concatenate the parts of one object (one material) into a single named mesh."""
    return finish(concatenate(list(parts)), name)


def label(prefix: str, index: int) -> str:
    """Short object label such as ``column_03``."""
    return f"{prefix}_{index:02d}"


def yaw(angle: float) -> np.ndarray:
    """4x4 rotation about +Y; local +X maps to (cos a, 0, -sin a)."""
    return tf.rotation_matrix(angle, [0.0, 1.0, 0.0])


def placed(mesh: trimesh.Trimesh, pos: Vec3, angle: float = 0.0) -> trimesh.Trimesh:
    """Rotate a mesh about +Y, then move its local origin to `pos` (in place)."""
    matrix = yaw(angle)
    matrix[:3, 3] = pos
    return mesh.apply_transform(matrix)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniformly random 4x4 rotation drawn from `rng` (trimesh's own helper uses global state)."""
    quaternion = rng.normal(size=4)
    return tf.quaternion_matrix(quaternion / np.linalg.norm(quaternion))


def hexahedra(corners: np.ndarray) -> trimesh.Trimesh:
    """Closed mesh of N deformed boxes from corners shaped (N, 2, 2, 2, 3), indexed [ix, iy, iz].

    The corner frame must be right-handed (as for an axis-aligned box) for outward winding.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 2, 2, 2, 3)
    count = len(corners)
    vertices = corners[:, _BOX_CORNER[:, 0], _BOX_CORNER[:, 1], _BOX_CORNER[:, 2]]
    faces = _BOX_FACES[None] + 8 * np.arange(count)[:, None, None]
    return trimesh.Trimesh(vertices.reshape(-1, 3), faces.reshape(-1, 3), process=False)


def boxes(lo: np.ndarray, hi: np.ndarray) -> trimesh.Trimesh:
    """Axis-aligned boxes from (N, 3) min and max corners, skipping empty ones."""
    lo = np.atleast_2d(np.asarray(lo, dtype=np.float64))
    hi = np.atleast_2d(np.asarray(hi, dtype=np.float64))
    keep = np.all(hi - lo > 1e-6, axis=1)
    lo, hi = lo[keep], hi[keep]
    pick = np.stack([lo, hi], axis=1)
    idx = np.indices((2, 2, 2)).reshape(3, -1).T
    corners = np.stack(
        [pick[:, idx[:, 0], 0], pick[:, idx[:, 1], 1], pick[:, idx[:, 2], 2]], axis=-1
    )
    return hexahedra(corners.reshape(-1, 2, 2, 2, 3))


def box(size: Vec3, pos: Vec3 = (0.0, 0.0, 0.0), angle: float = 0.0) -> trimesh.Trimesh:
    """Box of `size` whose bottom face is centred on `pos`, turned by `angle` about +Y."""
    half = np.asarray(size, dtype=np.float64) / 2
    lo = np.array([-half[0], 0.0, -half[2]])
    hi = np.array([half[0], 2 * half[1], half[2]])
    return placed(boxes(lo, hi), pos, angle)


def prism(polygon: Sequence[Vec2], depth: float) -> trimesh.Trimesh:
    """Extrude a convex 2D polygon (local XY) along +Z from 0 to `depth`; closed, outward."""
    points = np.asarray(polygon, dtype=np.float64)
    x, y = points[:, 0], points[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0:
        points = points[::-1]
    n = len(points)
    vertices = np.vstack(
        [np.column_stack([points, np.zeros(n)]), np.column_stack([points, np.full(n, depth)])]
    )
    i = np.arange(n)
    j = (i + 1) % n
    fan = np.arange(1, n - 1)
    faces = np.vstack(
        [
            np.column_stack([np.zeros(n - 2, int), fan + 1, fan]),
            np.column_stack([np.full(n - 2, n), fan + n, fan + 1 + n]),
            np.column_stack([i, j, j + n]),
            np.column_stack([i, j + n, i + n]),
        ]
    )
    return trimesh.Trimesh(vertices, faces, process=False)


def lathe(
    profile: Sequence[Vec2], pos: Vec3 = (0.0, 0.0, 0.0), sections: int = 16
) -> trimesh.Trimesh:
    """Solid of revolution about +Y from (radius, height) points running axis-bottom to axis-top."""
    mesh = trimesh.creation.revolve(np.asarray(profile, dtype=np.float64), sections=sections)
    mesh.apply_transform(_Z_TO_Y)
    return mesh.apply_translation(pos)


def cylinder(radius: float, height: float, pos: Vec3, sections: int = 16) -> trimesh.Trimesh:
    """Upright cylinder standing on `pos`."""
    return frustum(radius, radius, height, pos, sections)


def frustum(
    r_bottom: float, r_top: float, height: float, pos: Vec3, sections: int = 16
) -> trimesh.Trimesh:
    """Upright truncated cone standing on `pos` (a cone when `r_top` is 0)."""
    profile = [(0.0, 0.0), (r_bottom, 0.0), (r_top, height), (0.0, height)]
    if r_top <= 0:
        profile = profile[:2] + [(0.0, height)]
    return lathe(profile, pos, sections)


def cylinder_between(p0: Vec3, p1: Vec3, radius: float, sections: int = 16) -> trimesh.Trimesh:
    """Cylinder along the segment p0 -> p1 (wheels, logs, rails)."""
    segment = np.array([p0, p1], dtype=np.float64)
    return trimesh.creation.cylinder(radius=radius, segment=segment, sections=sections)


def ellipsoid(radii: Vec3, pos: Vec3, subdivisions: int = 2) -> trimesh.Trimesh:
    """Axis-aligned ellipsoid centred on `pos`."""
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    mesh.vertices = mesh.vertices * np.asarray(radii, dtype=np.float64)
    return mesh.apply_translation(pos)


def superellipsoid(
    size: Vec3, pos: Vec3, exponent: float = 0.4, subdivisions: int = 2
) -> trimesh.Trimesh:
    """Rounded box of `size` centred on `pos`; `exponent` < 1 squares it off (bread, cushions)."""
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    unit = mesh.vertices
    mesh.vertices = np.sign(unit) * np.abs(unit) ** exponent * (np.asarray(size) / 2)
    return mesh.apply_translation(pos)


class SmoothNoise:
    """Sum of random plane waves: a smooth, deterministic noise field of unit deviation."""

    def __init__(
        self, rng: np.random.Generator, dim: int, wavelength: float, waves: int = 10
    ) -> None:
        """Draw `waves` plane waves with wavelengths scattered around `wavelength`."""
        directions = rng.normal(size=(waves, dim))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        lengths = wavelength * rng.uniform(0.35, 1.5, waves)
        self.freq = directions * (2 * np.pi / lengths)[:, None]
        self.phase = rng.uniform(0.0, 2 * np.pi, waves)
        weight = lengths / wavelength
        self.weight = weight / np.sqrt(0.5 * np.sum(weight**2))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Noise values at (N, dim) points."""
        return np.sin(np.asarray(points) @ self.freq.T + self.phase) @ self.weight


def displaced_sphere(
    rng: np.random.Generator, radii: Vec3, roughness: float = 0.15, subdivisions: int = 2
) -> trimesh.Trimesh:
    """Lumpy ellipsoid at the origin (rocks, boulders, tree crowns); stays star-shaped."""
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    unit = mesh.vertices
    noise = SmoothNoise(rng, 3, wavelength=1.6, waves=8)
    scale = 1.0 + roughness * np.clip(noise(unit), -2.5, 2.5)
    mesh.vertices = unit * scale[:, None] * np.asarray(radii, dtype=np.float64)
    return mesh


class Heightfield:
    """Smooth random terrain height h(x, z) around y = 0."""

    def __init__(self, rng: np.random.Generator, amplitude: float, wavelength: float) -> None:
        """Terrain of deviation `amplitude` metres whose hills are about `wavelength` apart."""
        self.amplitude = amplitude
        self.noise = SmoothNoise(rng, 2, wavelength)

    def __call__(self, x: np.ndarray | float, z: np.ndarray | float) -> np.ndarray:
        """Terrain height at the given coordinates."""
        points = np.stack(np.broadcast_arrays(x, z), axis=-1).astype(np.float64)
        return self.amplitude * self.noise(points.reshape(-1, 2)).reshape(points.shape[:-1])

    def mesh(self, half: float, cells: int, name: str = "ground") -> trimesh.Trimesh:
        """Displaced square grid of side 2*half, wound so that its normals face +Y."""
        axis = np.linspace(-half, half, cells + 1)
        gx, gz = np.meshgrid(axis, axis, indexing="ij")
        vertices = np.column_stack([gx.ravel(), self(gx, gz).ravel(), gz.ravel()])
        index = np.arange((cells + 1) ** 2).reshape(cells + 1, cells + 1)
        a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
        c, d = index[1:, 1:].ravel(), index[:-1, 1:].ravel()
        faces = np.vstack([np.column_stack([a, d, b]), np.column_stack([b, d, c])])
        return finish(trimesh.Trimesh(vertices, faces, process=False), name)


def ground_slab(
    size_x: float, size_z: float, name: str = "ground", centre: Vec2 = (0.0, 0.0)
) -> trimesh.Trimesh:
    """Flat ground: a 0.2 m thick slab whose top face is y = 0."""
    slab = box((size_x, 0.2, size_z), (centre[0], -0.2, centre[1]))
    return finish(slab, name)


def scatter(
    rng: np.random.Generator,
    radii: Sequence[float] | np.ndarray,
    half: Vec2,
    gap: float = 0.0,
    occupied: Sequence[tuple[float, float, float]] = (),
    tries: int = 40,
) -> list[tuple[int, float, float]]:
    """Place discs of the given radii in [-hx, hx] x [-hz, hz] without overlap.

    Rejection sampling; discs that find no room are dropped. Returns (index into radii, x, z)
    for each placed disc; `occupied` holds (x, z, r) discs to keep clear of.
    """
    taken = np.array(occupied, dtype=np.float64).reshape(-1, 3)
    result: list[tuple[int, float, float]] = []
    for index, radius in enumerate(radii):
        limit = np.array([half[0] - radius, half[1] - radius])
        if np.any(limit <= 0):
            continue
        for _ in range(tries):
            x, z = rng.uniform(-limit, limit)
            dist = np.hypot(taken[:, 0] - x, taken[:, 1] - z)
            if np.all(dist >= taken[:, 2] + radius + gap):
                taken = np.vstack([taken, (x, z, radius)])
                result.append((index, float(x), float(z)))
                break
    return result


def panel(
    width: float, height: float, thickness: float, holes: Sequence[Hole] = ()
) -> trimesh.Trimesh:
    """Wall panel in local frame (u in [0, width] along X, y up, thickness centred on z = 0).

    Holes (see `Hole`) may have any size; the panel is cut into a grid along the hole edges and
    the solid cells of each vertical strip are merged into boxes.
    """
    rects = np.array(
        [(width / 2 + off - w / 2, width / 2 + off + w / 2, b, t) for off, w, b, t in holes]
    ).reshape(-1, 4)
    us = np.unique(np.clip([0.0, width, *rects[:, :2].ravel()], 0.0, width))
    vs = np.unique(np.clip([0.0, height, *rects[:, 2:].ravel()], 0.0, height))
    mid_v = (vs[:-1] + vs[1:]) / 2
    lo, hi = [], []
    for u0, u1 in zip(us[:-1], us[1:], strict=True):
        mid_u = (u0 + u1) / 2
        inside = (rects[:, 0] < mid_u) & (mid_u < rects[:, 1])
        hits = rects[inside]
        cut = np.any((hits[:, 2, None] < mid_v) & (mid_v < hits[:, 3, None]), axis=0)
        edges = np.flatnonzero(np.diff(np.concatenate([[1], cut.astype(int), [1]])))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            lo.append((u0, vs[start], -thickness / 2))
            hi.append((u1, vs[stop], thickness / 2))
    return boxes(np.array(lo), np.array(hi))


def wall(
    p0: Vec2,
    p1: Vec2,
    height: float,
    thickness: float,
    holes: Sequence[Hole] = (),
    base: float = 0.0,
) -> trimesh.Trimesh:
    """Straight wall on the ground line p0 -> p1 (x, z) from y = base, with rectangular holes."""
    dx, dz = p1[0] - p0[0], p1[1] - p0[1]
    mesh = panel(float(np.hypot(dx, dz)), height, thickness, holes)
    return placed(mesh, (p0[0], base, p0[1]), float(np.arctan2(-dz, dx)))


def enclosure(
    half_x: float,
    half_z: float,
    height: float,
    thickness: float,
    holes: Mapping[str, Sequence[Hole]],
) -> list[trimesh.Trimesh]:
    """Four walls just outside the rectangle |x| <= half_x, |z| <= half_z, one object each.

    `holes` maps "north" (+z), "south", "east" (+x), "west" to openings; offsets run along +x
    for north/south walls and along +z for east/west walls.
    """
    t = thickness
    ox, oz = half_x + t / 2, half_z + t / 2
    lines = {
        "north": ((-ox - t / 2, oz), (ox + t / 2, oz)),
        "south": ((-ox - t / 2, -oz), (ox + t / 2, -oz)),
        "east": ((ox, -half_z), (ox, half_z)),
        "west": ((-ox, -half_z), (-ox, half_z)),
    }
    return [
        finish(wall(p0, p1, height, t, holes.get(side, ())), f"wall_{side}")
        for side, (p0, p1) in lines.items()
    ]


def _ring_sectors(inner: np.ndarray, outer: np.ndarray, depth: float) -> trimesh.Trimesh:
    """Quad prisms between consecutive inner/outer XY points, extruded on z in +-depth/2."""
    inner = np.asarray(inner, dtype=np.float64)
    outer = np.asarray(outer, dtype=np.float64)
    corners = np.empty((len(inner) - 1, 2, 2, 2, 3))
    for iy, sl in ((0, slice(None, -1)), (1, slice(1, None))):
        for ix, ring in ((0, inner), (1, outer)):
            for iz, z in ((0, -depth / 2), (1, depth / 2)):
                corners[:, ix, iy, iz, :2] = ring[sl]
                corners[:, ix, iy, iz, 2] = z
    return hexahedra(corners)


def _arc(radius: float, angles: np.ndarray) -> np.ndarray:
    """Points on a circle of `radius` at the given angles (local XY)."""
    return radius * np.column_stack([np.cos(angles), np.sin(angles)])


def arch_ring(radius: float, thickness: float, depth: float, segments: int = 12) -> trimesh.Trimesh:
    """Segmented semicircular band in local XY (springing on y = 0, centre at origin)."""
    angles = np.linspace(0.0, np.pi, segments + 1)
    return _ring_sectors(_arc(radius, angles), _arc(radius + thickness, angles), depth)


def arch_wall(
    radius: float, half_width: float, height: float, depth: float, segments: int = 12
) -> trimesh.Trimesh:
    """Rectangular block |x| <= half_width, 0 <= y <= height pierced by a semicircular arch."""
    corner = np.arctan2(height, half_width)
    angles = np.unique(
        np.concatenate([np.linspace(0, np.pi, segments + 1), [corner, np.pi - corner]])
    )
    direction = np.column_stack([np.cos(angles), np.sin(angles)])
    limits = np.array([half_width, height])
    steps = np.abs(direction)
    reach = np.min(np.divide(limits, steps, out=np.full_like(steps, np.inf), where=steps > 1e-9), 1)
    return _ring_sectors(_arc(radius, angles), direction * reach[:, None], depth)


def column(
    pos: Vec3, height: float, radius: float, sections: int = 20, plinth: bool = True
) -> trimesh.Trimesh:
    """Classical column on `pos`: optional square plinth, moulded base, tapered shaft, capital."""
    x, y, z = pos
    abacus_h = 0.35 * radius
    plinth_h = 0.35 * radius if plinth else 0.0
    parts = [box((2.6 * radius, abacus_h, 2.6 * radius), (x, y + height - abacus_h, z))]
    if plinth:
        parts.append(box((2.7 * radius, plinth_h, 2.7 * radius), (x, y, z)))
    y0, y1 = plinth_h, height - abacus_h
    neck = y1 - 0.45 * radius
    profile = [
        (0.0, y0),
        (1.25 * radius, y0),
        (1.25 * radius, y0 + 0.15 * radius),
        (radius, y0 + 0.4 * radius),
        (1.02 * radius, y0 + 0.35 * (neck - y0)),
        (0.85 * radius, neck),
        (1.25 * radius, y1),
        (0.0, y1),
    ]
    parts.append(lathe(profile, (x, y, z), sections))
    return concatenate(parts)


def chair(pos: Vec3, angle: float, seat: float = 0.46) -> trimesh.Trimesh:
    """Four-legged chair facing local +z, back rest at -z."""
    w, leg = 0.44, 0.035
    lo = [(-w / 2, seat - 0.04, -w / 2), (-w / 2, seat, -w / 2 - 0.02)]
    hi = [(w / 2, seat, w / 2), (w / 2, seat + 0.45, -w / 2 + 0.02)]
    for sx in (-1, 1):
        for sz in (-1, 1):
            cx, cz = sx * (w / 2 - leg), sz * (w / 2 - leg)
            lo.append((cx - leg / 2, 0.0, cz - leg / 2))
            hi.append((cx + leg / 2, seat - 0.04, cz + leg / 2))
    return placed(boxes(np.array(lo), np.array(hi)), pos, angle)


def table(pos: Vec3, width: float, depth: float, height: float = 0.75) -> trimesh.Trimesh:
    """Table with a 4 cm top and four square legs; `width` along local x."""
    leg, top = 0.06, 0.04
    lo = [(-width / 2, height - top, -depth / 2)]
    hi = [(width / 2, height, depth / 2)]
    for sx in (-1, 1):
        for sz in (-1, 1):
            cx, cz = sx * (width / 2 - 0.08), sz * (depth / 2 - 0.08)
            lo.append((cx - leg / 2, 0.0, cz - leg / 2))
            hi.append((cx + leg / 2, height - top, cz + leg / 2))
    return boxes(np.array(lo), np.array(hi)).apply_translation(pos)


def lamp_post(pos: Vec3, height: float, angle: float = 0.0) -> trimesh.Trimesh:
    """Street lamp: footing, pole, arm reaching along local +x and a lamp head."""
    x, y, z = pos
    arm = placed(
        boxes(np.array([(0.0, height - 0.12, -0.04)]), np.array([(1.1, height - 0.04, 0.04)])),
        (x, y, z),
        angle,
    )
    head = placed(box((0.5, 0.15, 0.25), (0.95, height - 0.2, 0.0)), (x, y, z), angle)
    return concatenate(
        [
            frustum(0.16, 0.12, 0.5, (x, y, z), 12),
            frustum(0.08, 0.05, height, (x, y, z), 12),
            arm,
            head,
        ]
    )
