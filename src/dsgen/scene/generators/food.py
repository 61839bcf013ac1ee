"""Food: dining tables laid with plates, cups, bowls of fruit, bread and cakes, with chairs."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    chair,
    concatenate,
    ellipsoid,
    finish,
    ground_slab,
    lathe,
    superellipsoid,
    table,
    yaw,
)

TOP = 0.75
PLATE = [(0, 0), (0.08, 0), (0.085, 0.008), (0.13, 0.02), (0.13, 0.024), (0.085, 0.013), (0, 0.013)]
CUP = [(0, 0), (0.035, 0), (0.042, 0.09), (0.038, 0.09), (0.032, 0.008), (0, 0.008)]
BOWL = [
    (0, 0),
    (0.05, 0),
    (0.1, 0.045),
    (0.125, 0.085),
    (0.118, 0.085),
    (0.093, 0.05),
    (0.045, 0.012),
    (0, 0.012),
]
"""Lathe profiles (radius, height) in metres, running from the axis at the bottom to the top."""


class _Namer:
    """Hands out numbered labels per kind so every object gets a unique short name."""

    def __init__(self) -> None:
        """Start every kind at number 0."""
        self.counts: dict[str, int] = {}

    def __call__(self, kind: str) -> str:
        """Next label for `kind`, e.g. ``plate_04``."""
        index = self.counts.get(kind, 0)
        self.counts[kind] = index + 1
        return f"{kind}_{index:02d}"


def _fruit(rng: np.random.Generator, pos: np.ndarray) -> trimesh.Trimesh:
    """Apple, orange, lemon or pear centred above `pos` (which is its resting point)."""
    kind = rng.integers(0, 4)
    if kind == 3:
        r = rng.uniform(0.03, 0.04)
        profile = [
            (0, 0),
            (r, 0.25 * r),
            (1.1 * r, r),
            (0.55 * r, 2 * r),
            (0.4 * r, 2.6 * r),
            (0, 2.7 * r),
        ]
        return lathe(profile, pos, 12)
    radius = rng.uniform(0.03, 0.045)
    radii = radius * np.array([(1, 0.9, 1), (1, 1, 1), (1.35, 0.95, 0.95)][kind])
    fruit = ellipsoid(radii, pos + (0, radii[1], 0), 2)
    return fruit.apply_transform(_about(pos, rng.uniform(0, 2 * np.pi)))


def _about(pos: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by `angle` about the vertical axis through `pos`."""
    return trimesh.transformations.rotation_matrix(angle, [0, 1, 0], point=pos)


def _bowl_of_fruit(
    rng: np.random.Generator, pos: np.ndarray, name: _Namer
) -> list[trimesh.Trimesh]:
    """Bowl with a small pile of fruit inside it."""
    meshes = [finish(lathe(BOWL, pos, 20), name("bowl"))]
    for k in range(int(rng.integers(3, 7))):
        ring = 0.0 if k == 0 else 0.05
        angle = rng.uniform(0, 2 * np.pi)
        spot = pos + (
            ring * np.cos(angle),
            0.012 + 0.02 * (k > 0) + 0.03 * (k > 3),
            ring * np.sin(angle),
        )
        meshes.append(finish(_fruit(rng, spot), name("fruit")))
    return meshes


def _bread(rng: np.random.Generator, pos: np.ndarray, name: _Namer) -> list[trimesh.Trimesh]:
    """A loaf or a baguette on a wooden board."""
    board = superellipsoid((0.42, 0.02, 0.26), pos + (0, 0.01, 0), 0.2, 2)
    long = rng.random() < 0.5
    size = (0.38, 0.06, 0.07) if long else (0.26, 0.11, 0.14) * rng.uniform(0.9, 1.1, 3)
    loaf = superellipsoid(size, pos + (0, 0.02 + size[1] / 2, 0), 0.5, 2)
    return [finish(board, name("board")), finish(loaf, name("bread"))]


def _cake(rng: np.random.Generator, pos: np.ndarray, name: _Namer) -> list[trimesh.Trimesh]:
    """Round tiered cake on a stand."""
    r = rng.uniform(0.09, 0.13)
    stand = [(0, 0), (0.06, 0), (0.02, 0.01), (0.02, 0.07), (r + 0.03, 0.08), (0, 0.085)]
    tiers = [(0, 0), (r, 0), (r, 0.08), (0.7 * r, 0.08), (0.7 * r, 0.14), (0, 0.14)]
    cake = lathe(tiers, pos + (0, 0.085, 0), 20)
    return [finish(lathe(stand, pos, 20), name("cake_stand")), finish(cake, name("cake"))]


def _setting(
    rng: np.random.Generator, pos: np.ndarray, facing: float, name: _Namer
) -> list[trimesh.Trimesh]:
    """Place setting for one diner: plate with maybe some food, a cup beside it."""
    meshes = [finish(lathe(PLATE, pos, 20), name("plate"))]
    cup_pos = pos + yaw(facing)[:3, :3] @ np.array([0.2, 0.0, -0.12])
    cup = lathe(CUP, cup_pos, 16)
    handle = trimesh.creation.torus(0.025, 0.006, 12, 6)
    handle.apply_translation(cup_pos + (0.04, 0.05, 0))
    meshes.append(finish(concatenate([cup, handle]), name("cup")))
    if rng.random() < 0.6:
        meshes.append(finish(_fruit(rng, pos + (0, 0.013, 0)), name("fruit")))
    return meshes


def _laid_table(
    rng: np.random.Generator, x: float, z: float, name: _Namer
) -> list[trimesh.Trimesh]:
    """Table with chairs, a place setting per chair and shared dishes down the middle."""
    width, depth = rng.uniform(2.2, 3.2), rng.uniform(1.0, 1.2)
    meshes = [finish(table((x, 0.0, z), width, depth, TOP), name("table"))]
    seats = max(int(width // 0.7), 2)
    for k in range(seats):
        sx = x + (k + 0.5) * width / seats - width / 2
        for sz, facing in ((-1, 0.0), (1, np.pi)):
            if rng.random() < 0.85:
                seat = (sx, 0.0, z + sz * (depth / 2 + 0.2 + rng.uniform(0, 0.2)))
                meshes.append(finish(chair(seat, facing + rng.uniform(-0.2, 0.2)), name("chair")))
            plate = np.array([sx, TOP, z + sz * (depth / 2 - 0.2)])
            meshes += _setting(rng, plate, facing, name)
    dishes = (_bowl_of_fruit, _bread, _cake)
    for k, cx in enumerate(
        np.linspace(-width / 2 + 0.35, width / 2 - 0.35, max(int(width // 0.55), 2))
    ):
        centre = np.array([x + cx, TOP, z + rng.uniform(-0.06, 0.06)])
        meshes += dishes[(k + int(rng.integers(0, 3))) % 3](rng, centre, name)
    return meshes


def _buffet(
    rng: np.random.Generator, half_x: float, half_z: float, name: _Namer
) -> list[trimesh.Trimesh]:
    """Side table against the back wall stacked with plates and bowls of fruit."""
    width = rng.uniform(1.6, 2.4)
    x, z = rng.uniform(-half_x + 1.5, half_x - 1.5), half_z - 0.45
    meshes = [finish(table((x, 0.0, z), width, 0.6, 0.9), name("table"))]
    stack = [lathe(PLATE, (x - width / 2 + 0.25, 0.9 + 0.014 * k, z), 20) for k in range(8)]
    meshes.append(finish(concatenate(stack), name("plates")))
    for cx in np.linspace(x - width / 2 + 0.6, x + width / 2 - 0.2, 3):
        meshes += _bowl_of_fruit(rng, np.array([cx, 0.9, z]), name)
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one dining scene from `rng`: one or two laid tables and a buffet on a floor."""
    half_x, half_z = rng.uniform(4.0, 5.0), rng.uniform(3.5, 4.2)
    name = _Namer()
    meshes = [ground_slab(2 * half_x, 2 * half_z, "floor")]
    count = int(rng.integers(1, 3))
    for k in range(count):
        z = (k - (count - 1) / 2) * 2.4 - 0.5
        meshes += _laid_table(rng, rng.uniform(-1.0, 1.0), z, name)
    meshes += _buffet(rng, half_x, half_z, name)
    return meshes
