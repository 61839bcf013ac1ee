"""Garden (test split): cross paths round a fountain, hedged parterres, benches, small trees."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    box,
    boxes,
    concatenate,
    ellipsoid,
    finish,
    frustum,
    ground_slab,
    label,
    lathe,
    placed,
    superellipsoid,
    yaw,
)

PATH = 0.03
BASIN = [(0, 0), (3.0, 0), (3.0, 0.55), (2.7, 0.55), (2.7, 0.2), (0, 0.2)]
"""Fountain basin lathe profile (radius, height): a low round wall around a shallow floor."""


def _fountain(radius: float) -> list[trimesh.Trimesh]:
    """Round basin with a pedestal, an upper bowl and a finial, scaled to `radius`."""
    s = radius / 3.0
    basin = lathe([(r * s, y * s) for r, y in BASIN], (0.0, 0.0, 0.0), 48)
    column = [(0, 0), (0.45, 0), (0.45, 0.2), (0.25, 0.35), (0.2, 1.3), (0.35, 1.4), (0, 1.4)]
    bowl = [(0, 0), (0.3, 0), (1.1, 0.35), (1.1, 0.45), (1.0, 0.45), (0.25, 0.15), (0, 0.15)]
    finial = [(0, 0), (0.12, 0), (0.08, 0.4), (0.18, 0.55), (0, 0.8)]
    parts = [
        lathe([(r * s, y * s) for r, y in column], (0.0, 0.2 * s, 0.0), 24),
        lathe([(r * s, y * s) for r, y in bowl], (0.0, 1.6 * s, 0.0), 32),
        lathe([(r * s, y * s) for r, y in finial], (0.0, 1.75 * s, 0.0), 16),
    ]
    return [finish(basin, "fountain_basin"), finish(concatenate(parts), "fountain")]


def _paths(half: float, width: float, plaza: float) -> list[trimesh.Trimesh]:
    """Gravel cross paths and a round plaza, with stone edging kerbs along the path sides."""
    w = width / 2
    lo, hi = [(-half, 0, -w), (-w, 0, -half)], [(half, PATH, w), (w, PATH, half)]
    gravel = boxes(np.array(lo), np.array(hi))
    plaza_disc = lathe([(0, 0), (plaza, 0), (plaza, PATH), (0, PATH)], (0.0, 0.0, 0.0), 48)
    lo, hi = [], []
    for a, b in ((-half, -plaza), (plaza, half)):
        for side in (-1, 1):
            e = side * w
            lo += [(a, 0, min(e, e + side * 0.08)), (min(e, e + side * 0.08), 0, a)]
            hi += [(b, 0.08, max(e, e + side * 0.08)), (max(e, e + side * 0.08), 0.08, b)]
    return [
        finish(concatenate([gravel, plaza_disc]), "path"),
        finish(boxes(np.array(lo), np.array(hi)), "path_edging"),
    ]


def _parterre(
    rng: np.random.Generator, x0: float, z0: float, size: float, index: int
) -> list[trimesh.Trimesh]:
    """Square bed in the +x/+z quadrant frame at (x0, z0): hedge border with a gap, inner beds."""
    height, thick = rng.uniform(0.6, 1.2), rng.uniform(0.5, 0.8)
    gap = rng.uniform(1.2, 1.8)
    segments = [
        ((x0 + size / 2, z0 + thick / 2), (size, thick)),
        ((x0 + size / 2, z0 + size - thick / 2), (size, thick)),
        ((x0 + size - thick / 2, z0 + size / 2), (thick, size - 2 * thick)),
        ((x0 + thick / 2, z0 + (size - gap) / 4 + thick / 2), (thick, (size - gap) / 2 - thick)),
        (
            (x0 + thick / 2, z0 + size - (size - gap) / 4 - thick / 2),
            (thick, (size - gap) / 2 - thick),
        ),
    ]
    hedges = [
        superellipsoid((sx, height, sz), (cx, height / 2 - 0.05, cz), 0.3)
        for (cx, cz), (sx, sz) in segments
    ]
    meshes = [finish(concatenate(hedges), label("hedge", index))]
    bed = size - 2 * thick - 1.6
    if bed > 0.5:
        centre = (x0 + size / 2, 0.0, z0 + size / 2)
        meshes.append(finish(box((bed, 0.25, bed), centre), label("flowerbed", index)))
        r = rng.uniform(0.3, 0.5)
        balls = [
            ellipsoid((r, r, r), (centre[0] + sx * bed / 2, r * 0.9, centre[2] + sz * bed / 2))
            for sx in (-1, 1)
            for sz in (-1, 1)
        ]
        meshes.append(finish(concatenate(balls), label("topiary", index)))
    return meshes


def _boundary(rng: np.random.Generator, half: float, gap: float) -> trimesh.Trimesh:
    """Tall hedge round the garden, opened where the paths leave it."""
    height, thick = rng.uniform(1.8, 2.4), 0.9
    edge = half + thick / 2
    length = half + thick - gap / 2
    middle = gap / 2 + length / 2
    parts = []
    for side in (-1, 1):
        for end in (-1, 1):
            along, across = end * middle, side * edge
            parts.append(superellipsoid((length, height, thick), (along, height / 2, across), 0.3))
            parts.append(superellipsoid((thick, height, length), (across, height / 2, along), 0.3))
    return concatenate(parts)


def _tree(rng: np.random.Generator, x: float, z: float) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Small ornamental tree: straight trunk with a clipped ball or cone topiary crown."""
    trunk_h = rng.uniform(1.0, 1.8)
    trunk = frustum(0.1, 0.07, trunk_h + 0.3, (x, 0.0, z), 10)
    r = rng.uniform(0.5, 0.9)
    if rng.random() < 0.5:
        crown = ellipsoid((r, r * rng.uniform(0.9, 1.2), r), (x, trunk_h + r * 0.9, z), 2)
    else:
        crown = frustum(r, 0.0, r * 2.8, (x, trunk_h, z), 20)
    return trunk, crown


def _bench(x: float, z: float, angle: float) -> trimesh.Trimesh:
    """Slatted park bench facing local +z with two side frames."""
    lo, hi = [], []
    for k in range(4):
        lo.append((-0.9, 0.42, -0.22 + k * 0.11))
        hi.append((0.9, 0.45, -0.14 + k * 0.11))
    for k in range(3):
        lo.append((-0.9, 0.55 + k * 0.12, -0.27))
        hi.append((0.9, 0.63 + k * 0.12, -0.24))
    for sx in (-0.8, 0.8):
        lo += [(sx - 0.03, 0.0, -0.24), (sx - 0.03, 0.0, -0.3)]
        hi += [(sx + 0.03, 0.42, 0.2), (sx + 0.03, 0.9, -0.24)]
    return placed(boxes(np.array(lo), np.array(hi)), (x, 0.0, z), angle)


def _quadrant(
    rng: np.random.Generator, half: float, edge: float, plaza: float, q: int
) -> list[trimesh.Trimesh]:
    """Contents of quadrant `q` built in the +x/+z frame, then turned into place about +Y."""
    corner = plaza / np.sqrt(2) + 0.4
    meshes = _parterre(rng, corner, corner, half - 1.0 - corner, q)
    for k in range(int(rng.integers(2, 5))):
        along, beside = rng.uniform(plaza + 1.0, half - 1.0), edge + 0.7
        x, z = (along, beside) if k % 2 else (beside, along)
        trunk, crown = _tree(rng, x, z)
        meshes += [
            finish(trunk, label("trunk", 10 * q + k)),
            finish(crown, label("crown", 10 * q + k)),
        ]
    turn = yaw(q * np.pi / 2)
    return [mesh.apply_transform(turn) for mesh in meshes]


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one garden from `rng`: four quadrants round a central fountain plaza."""
    half, width = rng.uniform(11.0, 17.0), rng.uniform(2.0, 3.0)
    plaza = rng.uniform(5.0, 6.5)
    meshes = [ground_slab(2 * half + 6, 2 * half + 6)]
    meshes += _paths(half, width, plaza)
    meshes += _fountain(plaza - rng.uniform(1.5, 2.5))
    for q in range(4):
        meshes += _quadrant(rng, half, width / 2, plaza, q)
    meshes.append(finish(_boundary(rng, half, width + 0.6), "hedge_boundary"))
    for i, angle in enumerate(np.arange(4) * np.pi / 2 + np.pi / 4):
        r = plaza - 0.6
        bench = _bench(r * np.sin(angle), r * np.cos(angle), angle + np.pi)
        meshes.append(finish(bench, label("bench", i)))
    return meshes
