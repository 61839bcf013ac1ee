"""Scrapyard (test split): piles of crushed boxes, tyre stacks, barrels, a corrugated fence."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    SmoothNoise,
    boxes,
    concatenate,
    cylinder_between,
    finish,
    ground_slab,
    label,
    lathe,
    random_rotation,
    scatter,
    yaw,
)

BARREL = [
    (0, 0),
    (0.28, 0),
    (0.29, 0.02),
    (0.3, 0.3),
    (0.31, 0.32),
    (0.3, 0.34),
    (0.3, 0.56),
    (0.31, 0.58),
    (0.3, 0.6),
    (0.29, 0.86),
    (0.28, 0.88),
    (0, 0.88),
]
"""Lathe profile (radius, height) of a steel drum with two rolling hoops."""


def _crushed_box(rng: np.random.Generator, size: np.ndarray) -> trimesh.Trimesh:
    """Subdivided box squashed, sheared and dented by smooth noise; centred at the origin."""
    mesh = trimesh.creation.box(size).subdivide().subdivide()
    noise = SmoothNoise(rng, 3, wavelength=float(size.min()) * 1.5, waves=6)
    vertices = mesh.vertices
    dent = 1.0 - 0.12 * np.abs(noise(vertices / size.max()))
    shear = np.eye(3)
    shear[0, 1], shear[2, 1] = rng.uniform(-0.3, 0.3, 2)
    mesh.vertices = (vertices * dent[:, None]) @ shear.T
    return mesh


def _pile(rng: np.random.Generator, cx: float, cz: float, radius: float) -> list[trimesh.Trimesh]:
    """Cone-shaped heap: items lower and larger at the rim, smaller and higher near the centre."""
    height = radius * rng.uniform(0.4, 0.7)
    items = []
    for _ in range(int(rng.integers(12, 30))):
        r = radius * np.sqrt(rng.uniform(0.0, 1.0))
        angle = rng.uniform(0, 2 * np.pi)
        size = rng.uniform([0.5, 0.2, 0.4], [2.2, 0.7, 1.5]) * (1.2 - 0.5 * (1 - r / radius))
        item = _crushed_box(rng, size).apply_transform(random_rotation(rng))
        y = height * (1 - r / radius) + 0.5 * (item.bounds[1, 1] - item.bounds[0, 1]) * 0.7
        items.append(item.apply_translation((cx + r * np.cos(angle), y, cz + r * np.sin(angle))))
    return items


def _bale_stack(rng: np.random.Generator, x: float, z: float) -> list[trimesh.Trimesh]:
    """Column of flattened car bales stacked along the fence, each slightly skewed."""
    bales, y = [], 0.0
    for _ in range(int(rng.integers(2, 6))):
        size = rng.uniform([3.0, 0.5, 1.4], [3.8, 0.8, 1.8])
        bale = _crushed_box(rng, size).apply_transform(yaw(rng.uniform(-0.12, 0.12)))
        bale.apply_translation((x, y - bale.bounds[0, 1], z + rng.uniform(-0.1, 0.1)))
        y = bale.bounds[1, 1] - 0.05
        bales.append(bale)
    return bales


def _tyre_stack(rng: np.random.Generator, x: float, z: float) -> trimesh.Trimesh:
    """Tyres lying flat in a slightly staggered stack."""
    major, minor = rng.uniform(0.26, 0.34), rng.uniform(0.09, 0.13)
    flat = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    tyres = []
    for k in range(int(rng.integers(1, 6))):
        tyre = trimesh.creation.torus(major, minor, 24, 10).apply_transform(flat)
        offset = rng.uniform(-0.05, 0.05, 2)
        tyres.append(tyre.apply_translation((x + offset[0], minor * (1 + 2 * k), z + offset[1])))
    return concatenate(tyres)


def _leaning_tyre(rng: np.random.Generator, x: float, z: float) -> trimesh.Trimesh:
    """A tyre standing on its tread, tilted, as if leaning against something."""
    major, minor = rng.uniform(0.26, 0.34), rng.uniform(0.09, 0.13)
    tyre = trimesh.creation.torus(major, minor, 24, 10)
    tilt = trimesh.transformations.rotation_matrix(rng.uniform(-0.3, 0.3), [1, 0, 0])
    tyre.apply_transform(yaw(rng.uniform(0, np.pi)) @ tilt)
    return tyre.apply_translation((x, -tyre.bounds[0, 1], z))


def _barrel(rng: np.random.Generator, x: float, z: float) -> trimesh.Trimesh:
    """Drum standing upright or lying on its side."""
    drum = lathe(BARREL, (0.0, 0.0, 0.0), 20)
    if rng.random() < 0.35:
        drum.apply_translation((0.0, -0.44, 0.0))
        drum.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]))
        drum.apply_transform(yaw(rng.uniform(0, np.pi)))
        drum.apply_translation((0.0, 0.3, 0.0))
    return drum.apply_translation((x, 0.0, z))


def _fence(half_x: float, half_z: float, gate: float) -> list[trimesh.Trimesh]:
    """Perimeter fence of steel posts and corrugated sheets, with a gate gap in the south side."""
    posts, lo, hi = [], [], []
    for x0, z0, x1, z1 in (
        (-half_x, -half_z, -gate / 2, -half_z),
        (gate / 2, -half_z, half_x, -half_z),
        (-half_x, half_z, half_x, half_z),
        (-half_x, -half_z, -half_x, half_z),
        (half_x, -half_z, half_x, half_z),
    ):
        length = np.hypot(x1 - x0, z1 - z0)
        along_x = z0 == z1
        for t in np.linspace(0.0, 1.0, max(round(length / 2.5), 1) + 1):
            px, pz = x0 + t * (x1 - x0), z0 + t * (z1 - z0)
            posts.append(cylinder_between((px, 0.0, pz), (px, 2.3, pz), 0.05, 10))
        ribs = np.arange(0.0, length, 0.1)
        for k, u in enumerate(ribs):
            depth = 0.03 if k % 2 else 0.0
            a, b = u, min(u + 0.1, length)
            if along_x:
                lo.append((x0 + a, 0.1, z0 - 0.01 + depth))
                hi.append((x0 + b, 2.1, z0 + 0.01 + depth))
            else:
                lo.append((x0 - 0.01 + depth, 0.1, z0 + a))
                hi.append((x0 + 0.01 + depth, 2.1, z0 + b))
    sheets = boxes(np.array(lo), np.array(hi))
    return [finish(concatenate(posts), "fence_posts"), finish(sheets, "fence_sheets")]


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one scrapyard from `rng`: heaps spread over the yard, loose tyres and drums between."""
    half_x, half_z = rng.uniform(12.0, 18.0), rng.uniform(10.0, 15.0)
    inner = (half_x - 1.0, half_z - 3.0)
    meshes = [ground_slab(2 * half_x + 8, 2 * half_z + 8)]
    meshes += _fence(half_x, half_z, rng.uniform(4.0, 6.0))
    radii = rng.uniform(2.0, 4.0, int(rng.integers(4, 9)))
    heaps = [(x, z, float(radii[i])) for i, x, z in scatter(rng, radii, inner, 1.0)]
    items = [item for x, z, r in heaps for item in _pile(rng, x, z, r)]
    for x in np.arange(-half_x + 2.5, half_x - 2.0, rng.uniform(4.0, 6.0)):
        items += _bale_stack(rng, float(x), half_z - 1.4)
    meshes += [finish(item, label("scrap", i)) for i, item in enumerate(items)]
    loose = scatter(rng, np.full(int(rng.integers(16, 30)), 0.5), inner, 0.1, heaps)
    for n, (i, x, z) in enumerate(loose):
        if n % 2:
            tyre = _tyre_stack(rng, x, z) if rng.random() < 0.6 else _leaning_tyre(rng, x, z)
            meshes.append(finish(tyre, label("tyres", i)))
        else:
            meshes.append(finish(_barrel(rng, x, z), label("barrel", i)))
    return meshes
