"""Warehouse: pallet racks in rows with boxes and crates on the shelves, under a beamed roof."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import trimesh

from ._parts import box, boxes, concatenate, enclosure, finish, ground_slab, label

UNIT, RACK_D, AISLE = 2.7, 1.1, 3.0


def _rack(length: float, levels: np.ndarray) -> trimesh.Trimesh:
    """Rack along local x from 0 to `length`: uprights every unit and a shelf deck per level."""
    lo, hi = [], []
    for x in np.linspace(0.0, length, round(length / UNIT) + 1):
        for z in (0.0, RACK_D - 0.08):
            lo.append((x - 0.04, 0.0, z))
            hi.append((x + 0.04, levels[-1] + 0.1, z + 0.08))
    for y in levels:
        lo.append((0.0, y - 0.06, 0.0))
        hi.append((length, y, RACK_D))
    return boxes(np.array(lo), np.array(hi))


def _goods(
    rng: np.random.Generator,
    span: tuple[float, float],
    y: float,
    room: float,
    z0: float,
    names: Iterator[int],
) -> list[trimesh.Trimesh]:
    """Boxes and crates on one shelf bay over `span` in x with `room` headroom, some stacked."""
    meshes = []
    x0, x1 = span
    x = x0 + rng.uniform(0.05, 0.3)
    while x < x1 - 0.4:
        size = rng.uniform([0.4, 0.25, 0.5], [1.2, room, RACK_D - 0.1])
        if x + size[0] > x1 - 0.05:
            break
        pos = (x + size[0] / 2, y, z0 + RACK_D / 2 + rng.uniform(-0.05, 0.05))
        if rng.random() < 0.7:
            kind, shape = "box", box(size, pos, rng.uniform(-0.08, 0.08))
            if rng.random() < 0.3 and size[1] < room / 2:
                top = box(size * 0.8, (pos[0], y + size[1], pos[2]), rng.uniform(-0.2, 0.2))
                shape = concatenate([shape, top])
        else:
            kind, shape = "crate", _crate(size, pos)
        meshes.append(finish(shape, label(kind, next(names))))
        x += size[0] + rng.uniform(0.05, 0.4)
    return meshes


def _crate(size: np.ndarray, pos: tuple) -> trimesh.Trimesh:
    """Slatted crate: an inner box with frame battens on its faces."""
    sx, sy, sz = size
    x, y, z = pos
    parts = [box((sx - 0.04, sy - 0.04, sz - 0.04), (x, y + 0.02, z))]
    for dy in (0.0, sy - 0.08):
        parts.append(box((sx, 0.08, sz), (x, y + dy, z)))
    for dx in (-1, 1):
        for dz in (-1, 1):
            parts.append(
                box((0.08, sy, 0.08), (x + dx * (sx / 2 - 0.04), y, z + dz * (sz / 2 - 0.04)))
            )
    return concatenate(parts)


def _rack_row(
    rng: np.random.Generator, x0: float, length: float, z0: float, index: int, names: Iterator[int]
) -> list[trimesh.Trimesh]:
    """One rack with goods on most bays of every level but the top deck."""
    levels = np.linspace(0.15, rng.uniform(4.0, 6.0), int(rng.integers(3, 6)))
    room = min(levels[1] - levels[0] - 0.2, 1.0)
    rack = _rack(length, levels).apply_translation((x0, 0.0, z0))
    meshes = [finish(rack, label("rack", index))]
    for x in np.linspace(x0, x0 + length, round(length / UNIT) + 1)[:-1]:
        for y in levels[:-1]:
            if rng.random() < 0.6:
                meshes += _goods(rng, (x + 0.05, x + UNIT - 0.05), y, room, z0, names)
    return meshes


def _roof(half_x: float, half_z: float, height: float, spacing: float) -> list[trimesh.Trimesh]:
    """Roof slab plus transverse I-section beams hanging below it."""
    lo, hi = [], []
    for z in np.linspace(-half_z + 1.0, half_z - 1.0, round((2 * half_z - 2) / spacing) + 1):
        lo += [(-half_x, height - 0.08, z - 0.15), (-half_x, height - 0.6, z - 0.04)]
        hi += [(half_x, height, z + 0.15), (half_x, height - 0.08, z + 0.04)]
        lo.append((-half_x, height - 0.68, z - 0.15))
        hi.append((half_x, height - 0.6, z + 0.15))
    slab = box((2 * half_x + 0.6, 0.3, 2 * half_z + 0.6), (0.0, height, 0.0))
    return [finish(slab, "roof"), finish(boxes(np.array(lo), np.array(hi)), "roof_beams")]


def _pallets(
    rng: np.random.Generator, x: float, half_z: float, names: Iterator[int]
) -> list[trimesh.Trimesh]:
    """Pallets stacked with goods in the open loading area by the doors."""
    meshes = []
    for z in np.arange(-half_z + 1.0, half_z - 1.5, 2.6):
        if rng.random() < 0.5:
            continue
        deck = [box((1.2, 0.1, 0.8), (x, 0.0, z)), box((1.2, 0.03, 0.8), (x, 0.11, z))]
        meshes.append(finish(concatenate(deck), label("pallet", next(names))))
        load = box((1.1, rng.uniform(0.4, 1.4), 0.75), (x, 0.14, z), rng.uniform(-0.1, 0.1))
        meshes.append(finish(load, label("box", next(names))))
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one warehouse from `rng`; racks fill the west part, loading area by the east doors."""
    half_x, half_z = rng.uniform(11.0, 15.0), rng.uniform(8.0, 11.0)
    height = rng.uniform(7.5, 9.5)
    doors = [(float(z), 3.6, 0.0, 4.2) for z in np.linspace(-half_z / 2, half_z / 2, 2)]
    windows = [
        (float(x), 2.0, height - 2.2, height - 1.0) for x in np.linspace(-half_x + 3, half_x - 3, 4)
    ]
    holes = {"east": doors, "north": windows, "south": windows, "west": [(0.0, 1.0, 0.0, 2.2)]}
    meshes = [ground_slab(2 * half_x + 1, 2 * half_z + 1, "floor")]
    meshes += enclosure(half_x, half_z, height + 0.3, 0.3, holes)
    meshes += _roof(half_x, half_z, height, rng.uniform(4.0, 5.0))
    names = itertools.count()
    units = int((2 * half_x - 7.0) // UNIT)
    x0 = -half_x + 1.0
    z = -half_z + 0.3
    for row in itertools.count():
        if z + RACK_D > half_z - 0.3:
            break
        meshes += _rack_row(rng, x0, units * UNIT, z, row, names)
        z += RACK_D + (AISLE if row % 2 == 0 else 0.3) + rng.uniform(0.0, 0.4)
    meshes += _pallets(rng, half_x - 2.0, half_z, names)
    return meshes
