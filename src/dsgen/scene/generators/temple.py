"""Temple (test split): stepped platform, peripteral columns, cella, entablature, pediment roof."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    box,
    column,
    concatenate,
    cylinder_between,
    finish,
    ground_slab,
    hexahedra,
    label,
    prism,
    wall,
)


def _platform(half_x: float, half_z: float, steps: int, rise: float) -> trimesh.Trimesh:
    """Crepidoma: `steps` stacked slabs, each one tread narrower than the one below."""
    tread = 0.45
    parts = []
    for k in range(steps):
        grow = (steps - 1 - k) * tread
        size = (2 * (half_x + grow), rise, 2 * (half_z + grow))
        parts.append(box(size, (0.0, k * rise, 0.0)))
    return concatenate(parts)


def _peristasis(front: int, side: int, pitch: float) -> np.ndarray:
    """(x, z) of the columns on the outline of a `front` x `side` grid with spacing `pitch`."""
    xs = (np.arange(front) - (front - 1) / 2) * pitch
    zs = (np.arange(side) - (side - 1) / 2) * pitch
    ring = [(x, z) for z in (zs[0], zs[-1]) for x in xs]
    return np.array(ring + [(x, z) for x in (xs[0], xs[-1]) for z in zs[1:-1]])


def _entablature(half_x: float, half_z: float, y: float, depth: float) -> trimesh.Trimesh:
    """Architrave, frieze and cornice bands running round the colonnade as closed rectangles."""
    parts = []
    for y0, h, grow in ((0.0, 0.7, 0.0), (0.7, 0.7, -0.05), (1.4, 0.3, 0.25)):
        hx, hz, w = half_x + grow, half_z + grow, depth + 2 * grow
        for sz in (-1, 1):
            parts.append(box((2 * hx + w, h, w), (0.0, y + y0, sz * hz)))
        for sx in (-1, 1):
            parts.append(box((w, h, 2 * hz - w), (sx * hx, y + y0, 0.0)))
    return concatenate(parts)


def _roof(half_x: float, half_z: float, y: float, rise: float) -> list[trimesh.Trimesh]:
    """Triangular pediment mass along z and two overhanging roof slabs on its slopes."""
    gable = prism([(-half_x, 0.0), (half_x, 0.0), (0.0, rise)], 2 * half_z)
    gable.apply_translation((0.0, y, -half_z))
    slabs = []
    for side in (-1, 1):
        corners = np.empty((2, 2, 2, 3))
        eave, ridge = side * (half_x + 0.5), 0.0
        for ix, x in enumerate(sorted((eave, ridge))):
            drop = -0.2 if x == eave else rise
            for iy, t in enumerate((0.0, 0.25)):
                for iz, z in enumerate((-half_z - 0.4, half_z + 0.4)):
                    corners[ix, iy, iz] = (x, y + drop + t, z)
        slabs.append(hexahedra(corners[None]))
    return [finish(gable, "pediment"), finish(concatenate(slabs), "roof")]


def _cella(half_x: float, half_z: float, height: float, base: float) -> list[trimesh.Trimesh]:
    """Inner chamber walls with a tall doorway facing -z, and its ceiling slab."""
    t = 0.6
    door = [(0.0, 2.2, 0.0, min(5.0, height - 1.0))]
    lines = {
        "front": ((-half_x - t / 2, -half_z), (half_x + t / 2, -half_z), door),
        "back": ((-half_x - t / 2, half_z), (half_x + t / 2, half_z), ()),
        "left": ((-half_x, -half_z + t / 2), (-half_x, half_z - t / 2), ()),
        "right": ((half_x, -half_z + t / 2), (half_x, half_z - t / 2), ()),
    }
    meshes = [
        finish(wall(p0, p1, height, t, holes, base), f"cella_{name}")
        for name, (p0, p1, holes) in lines.items()
    ]
    ceiling = box((2 * half_x + t, 0.3, 2 * half_z + t), (0.0, base + height, 0.0))
    return [*meshes, finish(ceiling, "ceiling_cella")]


def _ruins(
    rng: np.random.Generator, half_x: float, half_z: float, radius: float
) -> list[trimesh.Trimesh]:
    """Fallen column drums and an altar block in the forecourt."""
    meshes = [finish(box((2.4, 1.1, 1.4), (0.0, 0.0, -half_z - 6.0)), "altar")]
    for i in range(int(rng.integers(3, 8))):
        x = rng.uniform(-half_x - 6, half_x + 6)
        forecourt = rng.random() < 0.6
        z = rng.uniform(-half_z - 8, -half_z - 2) if forecourt else rng.uniform(-half_z, half_z)
        if abs(x) < half_x + 2 and abs(z) < half_z + 2:
            x = np.sign(x + 1e-9) * (half_x + 4 + rng.uniform(0, 3))
        angle, length = rng.uniform(0, np.pi), rng.uniform(0.8, 2.5)
        r = radius * rng.uniform(0.85, 1.0)
        d = np.array([np.cos(angle), 0.0, np.sin(angle)]) * length / 2
        centre = np.array([x, r, z])
        meshes.append(finish(cylinder_between(centre - d, centre + d, r, 18), label("drum", i)))
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one temple from `rng`; the entrance faces -z."""
    front = int(rng.choice([6, 8]))
    side = int(rng.integers(11, 14)) if front == 6 else int(rng.integers(13, 16))
    pitch, radius = rng.uniform(2.3, 2.8), rng.uniform(0.45, 0.55)
    col_h = radius * 2 * rng.uniform(5.0, 6.0)
    steps, rise = 3, rng.uniform(0.3, 0.4)
    half_x, half_z = (front - 1) * pitch / 2, (side - 1) * pitch / 2
    floor = steps * rise
    top = floor + col_h
    meshes = [ground_slab(2 * half_x + 16, 2 * half_z + 20)]
    meshes.append(finish(_platform(half_x + 1.2, half_z + 1.2, steps, rise), "platform"))
    for i, (x, z) in enumerate(_peristasis(front, side, pitch)):
        shaft = column((x, floor, z), col_h, radius, 20, plinth=False)
        meshes.append(finish(shaft, label("column", i)))
    depth = 2.6 * radius
    meshes.append(finish(_entablature(half_x, half_z, top, depth), "entablature"))
    eave = depth / 2 + 0.25
    rise = rng.uniform(0.2, 0.28) * 2 * half_x
    meshes += _roof(half_x + eave, half_z + eave, top + 1.7, rise)
    meshes += _cella(half_x - pitch, half_z - 1.5 * pitch, col_h, floor)
    meshes += _ruins(rng, half_x, half_z, radius)
    return meshes
