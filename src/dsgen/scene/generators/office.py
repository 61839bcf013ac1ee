"""Office (test split): desk clusters with monitors, partitions, swivel chairs, cabinets, lights."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import trimesh

from ._parts import (
    box,
    boxes,
    concatenate,
    cylinder,
    displaced_sphere,
    enclosure,
    finish,
    frustum,
    ground_slab,
    label,
    placed,
)

DESK_W, DESK_D, DESK_H = 1.4, 0.8, 0.74


def _desk() -> trimesh.Trimesh:
    """Desk in local frame, user side at -z: top, two panel legs and a modesty panel."""
    w, d, top = DESK_W / 2, DESK_D / 2, DESK_H - 0.03
    lo = [
        (-w, top, -d),
        (-w + 0.02, 0, -d + 0.05),
        (w - 0.05, 0, -d + 0.05),
        (-w + 0.05, 0.3, d - 0.07),
    ]
    hi = [
        (w, DESK_H, d),
        (-w + 0.05, top, d - 0.05),
        (w - 0.02, top, d - 0.05),
        (w - 0.05, top, d - 0.05),
    ]
    return boxes(np.array(lo), np.array(hi))


def _monitor(rng: np.random.Generator) -> trimesh.Trimesh:
    """Flat screen on a stand, sitting on the desk top, facing -z."""
    width = rng.uniform(0.5, 0.65)
    parts = [
        box((0.22, 0.015, 0.18), (0.0, DESK_H, 0.12)),
        box((0.04, 0.3, 0.03), (0.0, DESK_H, 0.15)),
        box((width, width * 0.6, 0.03), (0.0, DESK_H + 0.12, 0.12)),
        box((0.45, 0.02, 0.15), (0.0, DESK_H, -0.15)),
    ]
    return concatenate(parts)


def _swivel_chair(rng: np.random.Generator) -> trimesh.Trimesh:
    """Office chair facing +z: five-star base, gas lift, padded seat and back."""
    parts = []
    for k in range(5):
        arm = box((0.05, 0.04, 0.32), (0.0, 0.05, 0.16))
        parts.append(placed(arm, (0.0, 0.0, 0.0), k * 2 * np.pi / 5))
        foot = placed(box((0.05, 0.05, 0.05), (0.0, 0.0, 0.3)), (0.0, 0.0, 0.0), k * 2 * np.pi / 5)
        parts.append(foot)
    seat_h = rng.uniform(0.44, 0.52)
    parts.append(cylinder(0.03, seat_h - 0.1, (0.0, 0.05, 0.0), 10))
    parts.append(box((0.48, 0.08, 0.46), (0.0, seat_h - 0.05, 0.0)))
    parts.append(box((0.06, 0.35, 0.04), (0.0, seat_h, -0.22)))
    parts.append(box((0.46, 0.5, 0.07), (0.0, seat_h + 0.18, -0.26)))
    return concatenate(parts)


def _workstation(
    rng: np.random.Generator, x: float, z: float, facing: float, n: int
) -> list[trimesh.Trimesh]:
    """Desk, monitor and chair for one person at (x, z), facing along `facing`."""
    desk = finish(placed(_desk(), (x, 0.0, z), facing), label("desk", n))
    screen = finish(placed(_monitor(rng), (x, 0.0, z), facing), label("monitor", n))
    pulled = (0.0, 0.0, -DESK_D / 2 - rng.uniform(0.2, 0.5))
    chair = placed(_swivel_chair(rng), pulled, rng.uniform(-0.6, 0.6))
    chair = finish(placed(chair, (x, 0.0, z), facing), label("chair", n))
    return [desk, screen, chair]


def _cluster(
    rng: np.random.Generator, x0: float, z: float, per_side: int, row: int, numbers: Iterator[int]
) -> list[trimesh.Trimesh]:
    """Two facing rows of desks with a screen partition along the spine at depth `z`."""
    meshes = []
    for k in range(per_side):
        x = x0 + (k + 0.5) * DESK_W
        for side in (-1, 1):
            facing = 0.0 if side < 0 else np.pi
            meshes += _workstation(rng, x, z + side * DESK_D / 2, facing, next(numbers))
    length = per_side * DESK_W
    partition = box((length, rng.uniform(1.15, 1.4), 0.05), (x0 + length / 2, 0.0, z))
    meshes.append(finish(partition, label("partition", row)))
    return meshes


def _cabinets(rng: np.random.Generator, half_x: float, half_z: float) -> list[trimesh.Trimesh]:
    """Filing cabinets with drawer fronts in a row against the north wall."""
    meshes = []
    count = int(rng.integers(3, 7))
    x = -half_x + 0.6
    for i in range(count):
        tall = rng.random() < 0.4
        height, drawers = (1.9, 5) if tall else (1.05, 3)
        z = half_z - 0.3
        parts = [box((0.8, height, 0.6), (x, 0.0, z))]
        for d in range(drawers):
            y = 0.05 + d * (height - 0.1) / drawers
            parts.append(box((0.74, (height - 0.1) / drawers - 0.03, 0.02), (x, y, z - 0.31)))
        meshes.append(finish(concatenate(parts), label("cabinet", i)))
        x += 0.82
    return meshes


def _meeting(rng: np.random.Generator, x: float, z: float) -> list[trimesh.Trimesh]:
    """Meeting table on two pedestals with swivel chairs round it."""
    length, depth = rng.uniform(2.2, 3.0), rng.uniform(1.0, 1.2)
    parts = [box((length, 0.04, depth), (x, 0.7, z))]
    for sx in (-1, 1):
        parts.append(box((0.12, 0.7, depth * 0.6), (x + sx * length / 3, 0.0, z)))
        parts.append(box((0.5, 0.03, depth * 0.7), (x + sx * length / 3, 0.0, z)))
    meshes = [finish(concatenate(parts), "meeting_table")]
    seats = [
        (dx, sz * (depth / 2 + 0.35), 0.0 if sz < 0 else np.pi)
        for dx in (-0.6, 0.6)
        for sz in (-1, 1)
    ]
    seats += [(sx * (length / 2 + 0.4), 0.0, -sx * np.pi / 2) for sx in (-1, 1)]
    for i, (dx, dz, facing) in enumerate(seats):
        chair = placed(_swivel_chair(rng), (x + dx, 0.0, z + dz), facing + rng.uniform(-0.4, 0.4))
        meshes.append(finish(chair, label("meeting_chair", i)))
    return meshes


def _plants(rng: np.random.Generator, half_x: float, half_z: float) -> list[trimesh.Trimesh]:
    """Potted plants along the east and south walls; pot and foliage are separate objects."""
    meshes = []
    for i in range(int(rng.integers(3, 6))):
        if i % 2:
            x, z = half_x - 0.4, rng.uniform(-half_z + 1.0, half_z - 3.0)
        else:
            x, z = rng.uniform(0.0, half_x - 1.0), -half_z + 0.4
        pot = frustum(0.2, 0.26, 0.45, (x, 0.0, z), 16)
        r = rng.uniform(0.3, 0.45)
        leaves = displaced_sphere(rng, (r, r * 1.6, r), 0.2).apply_translation(
            (x, 0.45 + r * 1.4, z)
        )
        meshes += [finish(pot, label("pot", i)), finish(leaves, label("plant", i))]
    return meshes


def _lights(half_x: float, half_z: float, height: float) -> list[trimesh.Trimesh]:
    """Suspended light panels in a grid under the ceiling."""
    meshes = []
    xs = np.arange(-half_x + 1.5, half_x - 1.0, 2.4)
    zs = np.arange(-half_z + 1.5, half_z - 1.0, 2.4)
    for i, (x, z) in enumerate(itertools.product(xs, zs)):
        meshes.append(finish(box((1.2, 0.06, 0.3), (x, height - 0.25, z)), label("light", i)))
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one open-plan office from `rng`; desks in the west, meeting space in the east."""
    half_x, half_z = rng.uniform(8.0, 11.0), rng.uniform(5.5, 8.0)
    height = rng.uniform(2.8, 3.2)
    spots = np.arange(-half_x + 1.5, half_x - 1.0, 2.5)
    holes = {
        "south": [(float(x), 1.8, 0.9, height - 0.4) for x in spots],
        "west": [(0.0, 1.0, 0.0, 2.1)],
        "east": [(float(half_z - 1.5), 1.8, 0.0, 2.2)],
    }
    meshes = [ground_slab(2 * half_x + 0.6, 2 * half_z + 0.6, "floor")]
    meshes += enclosure(half_x, half_z, height + 0.25, 0.25, holes)
    meshes.append(
        finish(box((2 * half_x + 0.5, 0.25, 2 * half_z + 0.5), (0.0, height, 0.0)), "ceiling")
    )
    meshes += _lights(half_x, half_z, height)
    numbers = itertools.count()
    per_side = int(rng.integers(2, 5))
    x0 = -half_x + 1.2
    z = -half_z + 1.9
    row = 0
    while z + DESK_D + 1.0 < half_z - 1.0:
        meshes += _cluster(rng, x0, z, per_side, row, numbers)
        z += 2 * DESK_D + rng.uniform(2.6, 3.2)
        row += 1
    meshes += _cabinets(rng, half_x, half_z)
    meshes += _meeting(rng, half_x - 3.2, rng.uniform(-1.0, 1.0))
    meshes += _plants(rng, half_x, half_z)
    for i, (px, pz) in enumerate(((half_x / 3, -half_z / 3), (half_x / 3, half_z / 3))):
        meshes.append(finish(box((0.5, height, 0.5), (px, 0.0, pz)), label("pillar", i)))
    return meshes
