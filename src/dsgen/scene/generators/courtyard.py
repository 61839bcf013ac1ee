"""Colonnade courtyard: an open court ringed by columns, architraves, roofed porticoes, walls."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    Hole,
    box,
    boxes,
    column,
    enclosure,
    finish,
    ground_slab,
    label,
    merge,
    scatter,
)

STYLOBATE = 0.3


def _column_ring(half_x: float, half_z: float, spacing: float) -> np.ndarray:
    """(x, z) positions of columns evenly spaced around the rectangle, corners included."""
    nx = max(round(2 * half_x / spacing), 2)
    nz = max(round(2 * half_z / spacing), 2)
    xs, zs = np.linspace(-half_x, half_x, nx + 1), np.linspace(-half_z, half_z, nz + 1)
    ring = [(x, z) for z in (-half_z, half_z) for x in xs]
    ring += [(x, z) for x in (-half_x, half_x) for z in zs[1:-1]]
    return np.array(ring)


def _frame(half_x: float, half_z: float, y0: float, y1: float, width: float) -> trimesh.Trimesh:
    """Rectangular ring of four beams of `width` centred on the rectangle's outline."""
    w = width / 2
    lo = [
        (-half_x - w, y0, -half_z - w),
        (-half_x - w, y0, half_z - w),
        (-half_x - w, y0, -half_z + w),
        (half_x - w, y0, -half_z + w),
    ]
    hi = [
        (half_x + w, y1, -half_z + w),
        (half_x + w, y1, half_z + w),
        (-half_x + w, y1, half_z - w),
        (half_x + w, y1, half_z - w),
    ]
    return boxes(np.array(lo), np.array(hi))


def _portico_roof(
    inner: tuple[float, float], outer: tuple[float, float], y: float
) -> trimesh.Trimesh:
    """Flat roof slab covering the walkway between the colonnade and the outer walls."""
    (ix, iz), (ox, oz) = inner, outer
    lo = [(-ox, y, -oz), (-ox, y, iz), (-ox, y, -iz), (ix, y, -iz)]
    hi = [(ox, y + 0.3, -iz), (ox, y + 0.3, oz), (-ix, y + 0.3, iz), (ox, y + 0.3, iz)]
    return boxes(np.array(lo), np.array(hi))


def _doors(rng: np.random.Generator, length: float, height: float) -> list[Hole]:
    """One or two door openings at random places along a wall of `length`."""
    count = int(rng.integers(1, 3))
    offsets = np.linspace(-length / 4, length / 4, count) if count > 1 else [0.0]
    return [(float(o + rng.uniform(-0.5, 0.5)), 1.6, 0.0, min(2.6, height - 0.6)) for o in offsets]


def _court_blocks(rng: np.random.Generator, half_x: float, half_z: float) -> list[trimesh.Trimesh]:
    """Pedestals and benches scattered in the open court for contact shadows."""
    radii = rng.uniform(0.4, 1.0, int(rng.integers(3, 7)))
    meshes = []
    for i, x, z in scatter(rng, radii, (half_x - 1, half_z - 1)):
        size = (1.2 * radii[i], rng.uniform(0.45, 1.2), radii[i] * rng.uniform(0.5, 1.2))
        meshes.append(finish(box(size, (x, 0.0, z)), label("block", i)))
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one courtyard scene from `rng`."""
    half_x, half_z = rng.uniform(7.0, 11.0), rng.uniform(6.0, 9.0)
    height, radius = rng.uniform(3.5, 5.0), rng.uniform(0.22, 0.32)
    depth = rng.uniform(3.0, 4.0)
    outer = (half_x + depth, half_z + depth)
    top = STYLOBATE + height
    beam = 2.6 * radius
    meshes = [ground_slab(2 * outer[0] + 10, 2 * outer[1] + 10)]
    edge = beam / 2 + 0.3
    walk = _frame(
        half_x + (depth - edge) / 2, half_z + (depth - edge) / 2, 0, STYLOBATE, depth + edge
    )
    meshes.append(finish(walk, "stylobate"))
    for i, (x, z) in enumerate(_column_ring(half_x, half_z, rng.uniform(2.6, 3.4))):
        meshes.append(finish(column((x, STYLOBATE, z), height, radius), label("column", i)))
    architrave = [
        _frame(half_x, half_z, top, top + 0.55, beam),
        _frame(half_x, half_z, top + 0.55, top + 0.75, beam + 0.3),
    ]
    meshes.append(merge(architrave, "architrave"))
    inner = (half_x - beam / 2, half_z - beam / 2)
    meshes.append(finish(_portico_roof(inner, outer, top + 0.75), "roof_portico"))
    wall_h = top + 1.6
    holes = {
        side: _doors(rng, 2 * (outer[0] if side in ("north", "south") else outer[1]), wall_h)
        for side in ("north", "south", "east", "west")
    }
    meshes += enclosure(outer[0], outer[1], wall_h, 0.5, holes)
    meshes += _court_blocks(rng, half_x - beam, half_z - beam)
    return meshes
