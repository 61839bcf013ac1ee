"""Street: a road along x with kerbed sidewalks, lamp posts and buildings with window recesses."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    Hole,
    box,
    boxes,
    concatenate,
    finish,
    ground_slab,
    label,
    lamp_post,
    panel,
    placed,
)

KERB = 0.15


def _facade_holes(rng: np.random.Generator, width: float, floors: int, storey: float) -> list[Hole]:
    """Window grid (one column per bay, one row per floor) plus a ground-floor door or shop."""
    bays = max(int(width // rng.uniform(2.2, 3.2)), 1)
    pitch = width / bays
    win_w, win_h = pitch * rng.uniform(0.35, 0.55), storey * rng.uniform(0.4, 0.55)
    shop = rng.random() < 0.5
    holes = []
    for b in range(bays):
        offset = float((b + 0.5) * pitch - width / 2)
        rows = range(1, floors) if shop or b == bays // 2 else range(floors)
        holes += [(offset, win_w, f * storey + 0.9, f * storey + 0.9 + win_h) for f in rows]
        if shop:
            holes.append((offset, pitch * 0.75, 0.3, storey * 0.8))
        elif b == bays // 2:
            holes.append((offset, min(win_w * 1.4, pitch * 0.8), 0.0, 2.3))
    return holes


def _building(rng: np.random.Generator, width: float) -> trimesh.Trimesh:
    """Building in local frame: footprint x in [0, width], z in [-depth, 0], facade facing +z."""
    storey = rng.uniform(3.0, 3.5)
    floors = int(rng.integers(2, 7))
    height = floors * storey + rng.uniform(0.4, 1.0)
    depth, recess = rng.uniform(8.0, 12.0), rng.uniform(0.25, 0.4)
    facade = panel(width, height, recess, _facade_holes(rng, width, floors, storey))
    parts = [
        boxes(np.array([(0.0, 0.0, -depth)]), np.array([(width, height, -recess)])),
        facade.apply_translation((0.0, 0.0, -recess / 2)),
        box((width + 0.1, 0.35, 0.7), (width / 2, height, -0.2)),
    ]
    if rng.random() < 0.5:
        parts.append(box((width, 0.25, 0.5), (width / 2, storey + 0.1, 0.2)))
    return concatenate(parts)


def _row(
    rng: np.random.Generator, half_len: float, z: float, north: bool, first: int
) -> list[trimesh.Trimesh]:
    """Buildings along one side of the street, lots of random width with occasional alleys."""
    meshes: list[trimesh.Trimesh] = []
    x = -half_len
    while x < half_len - 5.0:
        width = min(rng.uniform(6.0, 12.0), half_len - x)
        mesh = _building(rng, width)
        if north:
            placed(mesh, (x + width, 0.0, z), np.pi)
        else:
            placed(mesh, (x, 0.0, z))
        meshes.append(finish(mesh, label("building", first + len(meshes))))
        x += width + (rng.uniform(1.5, 3.0) if rng.random() < 0.25 else 0.0)
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one street scene from `rng`; the road centre line is the x axis."""
    half_len = rng.uniform(18.0, 26.0)
    road, walk = rng.uniform(3.5, 4.5), rng.uniform(2.5, 3.5)
    front = road + walk
    meshes = [ground_slab(2 * half_len + 6, 2 * front + 26, "ground")]
    for name, sz in (("north", 1), ("south", -1)):
        z0, z1 = sorted((sz * road, sz * front))
        kerb_z = (sz * road, sz * (road + 0.2))
        slab = boxes(
            np.array([(-half_len - 3, 0.0, z0), (-half_len - 3, 0.0, min(kerb_z))]),
            np.array([(half_len + 3, KERB, z1), (half_len + 3, KERB + 0.03, max(kerb_z))]),
        )
        meshes.append(finish(slab, f"sidewalk_{name}"))
    buildings = _row(rng, half_len, -front, False, 0)
    buildings += _row(rng, half_len, front, True, len(buildings))
    meshes += buildings
    spacing = rng.uniform(10.0, 14.0)
    for i, x in enumerate(np.arange(-half_len + 3, half_len - 2, spacing)):
        sz = 1 if i % 2 else -1
        lamp = lamp_post((x, KERB, sz * (road + 0.5)), rng.uniform(5.0, 6.5), np.pi / 2 * sz)
        meshes.append(finish(lamp, label("lamp", i)))
    for i, x in enumerate(rng.uniform(-half_len + 2, half_len - 2, int(rng.integers(3, 8)))):
        sz = 1 if rng.random() < 0.5 else -1
        bin_pos = (float(x), KERB, sz * (front - 0.6))
        meshes.append(finish(box((0.6, rng.uniform(0.8, 1.1), 0.6), bin_pos), label("bin", i)))
    return meshes
