"""Vaulted nave: a long hall with compound pillars, arcades, clerestory, barrel vault and ribs."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    arch_ring,
    arch_wall,
    box,
    boxes,
    concatenate,
    cylinder,
    finish,
    ground_slab,
    label,
    merge,
    placed,
    wall,
)

WALL = 0.6
PEW_LO = np.array([(-0.5, 0.42, -0.22), (-0.5, 0.42, 0.2), (-0.5, 0, -0.25), (0.48, 0, -0.25)])
PEW_HI = np.array([(0.5, 0.47, 0.22), (0.5, 0.95, 0.26), (-0.48, 0.9, 0.26), (0.5, 0.9, 0.26)])
"""Pew seat, back and two end boards for a pew of unit length (x is scaled by the length)."""


def _pillar(x: float, z: float, side: float, height: float) -> trimesh.Trimesh:
    """Compound pier: square core with four engaged shafts, a base and a capital."""
    shaft = 0.3 * side
    parts = [
        box((side * 1.3, 0.4, side * 1.3), (x, 0.0, z)),
        box((side, height - 0.7, side), (x, 0.4, z)),
        box((side * 1.35, 0.3, side * 1.35), (x, height - 0.3, z)),
    ]
    for dx, dz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        pos = (x + dx * side / 2, 0.4, z + dz * side / 2)
        parts.append(cylinder(shaft, height - 0.7, pos, 12))
    return concatenate(parts)


def _arcade(x: float, bay: float, bays: int, side: float, height: float) -> trimesh.Trimesh:
    """Row of arches spanning between pillars along z, springing from the capitals."""
    radius = (bay - side) / 2
    arches = [arch_wall(radius, bay / 2, radius + 0.8, 0.8 * side, 10) for _ in range(bays)]
    for i, arch in enumerate(arches):
        placed(arch, (x, height, (i + 0.5) * bay), np.pi / 2)
    return concatenate(arches)


def _pews(rng: np.random.Generator, half_w: float, z0: float, z1: float) -> list[trimesh.Trimesh]:
    """Two blocks of benches either side of a central aisle."""
    rows = np.arange(z0, z1, rng.uniform(1.0, 1.3))
    length = half_w - 1.6
    meshes = []
    for i, z in enumerate(rows):
        for sx in (-1, 1):
            cx = sx * (1.2 + length / 2)
            pew = placed(boxes(PEW_LO * [length, 1, 1], PEW_HI * [length, 1, 1]), (cx, 0.0, z))
            meshes.append(finish(pew, label("pew", 2 * i + (sx > 0))))
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one nave scene from `rng`; the hall runs along +z from z = 0."""
    bays, bay = int(rng.integers(6, 10)), rng.uniform(4.0, 5.0)
    length = bays * bay
    half_w, aisle = rng.uniform(5.0, 6.2), rng.uniform(3.5, 4.8)
    side, pier_h = rng.uniform(0.8, 1.1), rng.uniform(4.5, 6.0)
    axis = half_w + WALL / 2
    arcade_top = pier_h + (bay - side) / 2 + 0.8
    spring = arcade_top + rng.uniform(2.5, 3.5)
    outer = axis + aisle + WALL
    meshes = [ground_slab(2 * outer + 6, length + 8, centre=(0.0, length / 2))]
    for i in range(1, bays):
        for sx in (-1, 1):
            pillar = _pillar(sx * axis, i * bay, side, pier_h)
            meshes.append(finish(pillar, label("pillar", 2 * i + (sx > 0))))
    centres = [float((i + 0.5) * bay - length / 2) for i in range(bays)]
    for name, sx in (("left", -1), ("right", 1)):
        meshes.append(finish(_arcade(sx * axis, bay, bays, side, pier_h), f"arcade_{name}"))
        upper = spring - arcade_top
        windows = [(c, 1.4, 0.6, upper - 0.5) for c in centres]
        clerestory = wall((sx * axis, 0.0), (sx * axis, length), upper, WALL, windows, arcade_top)
        meshes.append(finish(clerestory, f"clerestory_{name}"))
        windows = [(c, 1.2, 1.6, arcade_top - 1.2) for c in centres]
        x_wall = sx * (axis + aisle + WALL / 2)
        aisle_wall = wall((x_wall, 0.0), (x_wall, length), arcade_top + 0.3, WALL, windows)
        meshes.append(finish(aisle_wall, f"wall_{name}"))
        x0, x1 = sorted((sx * (axis + WALL / 2), sx * (axis + aisle)))
        ceiling = boxes(
            np.array([(x0, arcade_top, 0.0)]), np.array([(x1, arcade_top + 0.3, length)])
        )
        meshes.append(finish(ceiling, f"ceiling_aisle_{name}"))
    vault = placed(arch_ring(half_w, 0.5, length, 16), (0.0, spring, length / 2))
    meshes.append(finish(vault, "vault"))
    ribs = [
        placed(arch_ring(half_w - 0.3, 0.35, 0.4, 16), (0.0, spring, i * bay))
        for i in range(1, bays)
    ]
    meshes.append(merge(ribs, "ribs"))
    crown = spring + half_w + 0.5
    door = [(0.0, 2.4, 0.0, 4.0)]
    for name, z in (("west", -WALL / 2), ("east", length + WALL / 2)):
        end = wall((-outer, z), (outer, z), crown, WALL, door if name == "west" else ())
        meshes.append(finish(end, f"wall_{name}"))
    altar = [
        box((4.0, 0.2, 2.6), (0.0, 0.0, length - 2.0)),
        box((2.0, 1.0, 0.9), (0.0, 0.2, length - 2.0)),
    ]
    meshes.append(merge(altar, "altar"))
    meshes += _pews(rng, half_w, 2.5, length - 2 * bay)
    return meshes
