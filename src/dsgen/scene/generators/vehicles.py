"""Car park: rows of parked car, van and truck-like assemblies between kerbed islands."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import trimesh

from ._parts import (
    box,
    boxes,
    concatenate,
    cylinder_between,
    finish,
    ground_slab,
    hexahedra,
    label,
    lamp_post,
    placed,
)

BAY_W, BAY_D, LANE = 2.6, 5.5, 6.5


def _cabin(length: float, width: float, height: float, slope: float) -> trimesh.Trimesh:
    """Cabin wedge on y = 0 along local z: narrower, shorter roof with sloped screens."""
    corners = np.empty((2, 2, 2, 3))
    for ix, sx in enumerate((-1, 1)):
        for iy, y in enumerate((0.0, height)):
            inset = 0.12 * iy
            for iz, sz in enumerate((-1, 1)):
                reach = length / 2 - iy * slope * (1.6 if sz > 0 else 0.8)
                corners[ix, iy, iz] = (sx * (width / 2 - inset), y, sz * reach)
    return hexahedra(corners[None])


def _wheels(length: float, width: float, radius: float, axles: int) -> trimesh.Trimesh:
    """Pairs of cylinder wheels with their axes along x."""
    parts = []
    for z in np.linspace(-length / 2 + 1.5 * radius + 0.3, length / 2 - 1.5 * radius - 0.3, axles):
        for sx in (-1, 1):
            x0 = sx * (width / 2 - 0.22)
            parts.append(cylinder_between((x0, radius, z), (x0 + sx * 0.22, radius, z), radius, 18))
    return concatenate(parts)


CABINS = {
    "car": ((4.3, 1.8, 0.7), (0.52, 0.55, -0.06, 0.3)),
    "suv": ((4.7, 1.9, 0.85), (0.6, 0.75, -0.08, 0.25)),
    "van": ((5.0, 2.0, 1.0), (0.85, 1.0, -0.05, 0.35)),
    "truck": ((5.3, 2.1, 1.0), None),
}
"""Body (length, width, height) and cabin (length fraction, height, z shift, slope) per kind;
no cabin means a truck, which gets a box cab and a cargo box instead."""


def _vehicle(rng: np.random.Generator) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Body (with cabin and bumpers) and wheels of a random car, van or truck, front at +z."""
    kind = str(rng.choice(["car", "car", "suv", "van", "truck"]))
    body_dims, cabin_dims = CABINS[kind]
    length, width, body_h = np.array(body_dims) * rng.uniform(0.92, 1.05, 3)
    radius = 0.34 if kind == "car" else 0.4
    clear = radius * 0.9
    top = clear + body_h
    parts = [box((width, body_h, length), (0.0, clear, 0.0))]
    for sz in (-1, 1):
        parts.append(box((width + 0.04, 0.2, 0.25), (0.0, clear, sz * (length / 2 - 0.1))))
    if cabin_dims is None:
        parts.append(box((width, 1.0, 1.6), (0.0, top, length / 2 - 0.9)))
        parts.append(
            box((width + 0.1, rng.uniform(1.5, 2.0), length - 2.0), (0.0, top - 0.3, -0.9))
        )
    else:
        frac, height, shift, slope = cabin_dims
        cabin = _cabin(length * frac, width, height * rng.uniform(0.9, 1.1), slope)
        parts.append(cabin.apply_translation((0.0, top, shift * length)))
    wheels = _wheels(length, width + 0.04, radius, 2 if cabin_dims else 3)
    return concatenate(parts), wheels


def _double_row(
    rng: np.random.Generator, z: float, bays: int, row: int, numbers: Iterator[int]
) -> list[trimesh.Trimesh]:
    """Two facing rows of bays either side of kerbed island `row` at depth `z`; ~75% occupied."""
    half = bays * BAY_W / 2
    island = boxes(np.array([(-half, 0.0, z - 0.6)]), np.array([(half, 0.15, z + 0.6)]))
    meshes = [finish(island, label("island", row))]
    for sz in (-1, 1):
        for b in range(bays):
            if rng.random() > 0.75:
                continue
            body, wheels = _vehicle(rng)
            x = -half + (b + 0.5) * BAY_W + rng.uniform(-0.15, 0.15)
            pos = (x, 0.0, z + sz * (0.6 + BAY_D / 2 + rng.uniform(-0.2, 0.1)))
            angle = (0.0 if rng.random() < 0.8 else np.pi) + (np.pi if sz > 0 else 0.0)
            angle += rng.uniform(-0.05, 0.05)
            index = next(numbers)
            meshes.append(finish(placed(body, pos, angle), label("vehicle", index)))
            meshes.append(finish(placed(wheels, pos, angle), label("wheels", index)))
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one car park from `rng`: double rows of bays separated by driving lanes."""
    bays, rows = int(rng.integers(8, 14)), int(rng.integers(2, 4))
    pitch = 1.2 + 2 * BAY_D + LANE
    half_x, half_z = bays * BAY_W / 2 + 4.0, rows * pitch / 2 + 2.0
    meshes = [ground_slab(2 * half_x, 2 * half_z)]
    numbers = itertools.count()
    for r in range(rows):
        z = (r - (rows - 1) / 2) * pitch
        meshes += _double_row(rng, z, bays, r, numbers)
        for i, x in enumerate((-bays * BAY_W / 2 + 0.5, bays * BAY_W / 2 - 0.5)):
            lamp = lamp_post((x, 0.15, z), rng.uniform(6.0, 8.0), rng.uniform(0, 2 * np.pi))
            meshes.append(finish(lamp, label("lamp", 2 * r + i)))
    kerb = [(-half_x, 0.0, -half_z), (-half_x, 0.0, half_z - 0.3)]
    kerb_hi = [(half_x, 0.15, -half_z + 0.3), (half_x, 0.15, half_z)]
    meshes.append(finish(boxes(np.array(kerb), np.array(kerb_hi)), "kerb_edge"))
    return meshes
