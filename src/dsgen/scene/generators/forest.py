"""Forest: conifers and broadleaf trees, rocks and fallen logs on gently rolling terrain."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    Heightfield,
    concatenate,
    cylinder_between,
    displaced_sphere,
    finish,
    frustum,
    label,
    random_rotation,
    scatter,
)


def _conifer(
    rng: np.random.Generator, x: float, y: float, z: float, crown: float
) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Tapered trunk plus a crown of stacked cones."""
    height = rng.uniform(3.0, 4.5) * crown
    trunk = frustum(0.1 * crown + 0.05, 0.04, height * 0.9, (x, y - 0.3, z), 10)
    tiers = int(rng.integers(3, 5))
    cones = []
    for k in range(tiers):
        base = height * (0.25 + 0.6 * k / tiers)
        radius = crown * (1.0 - 0.6 * k / tiers)
        cones.append(frustum(radius, 0.0, height - base, (x, y + base, z), 14))
    return trunk, concatenate(cones)


def _broadleaf(
    rng: np.random.Generator, x: float, y: float, z: float, crown: float
) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Trunk with a cluster of lumpy spheres as the crown."""
    clear = rng.uniform(1.8, 3.0) * crown / 2 + 1.0
    trunk = frustum(0.12 * crown + 0.06, 0.08 * crown, clear + crown * 0.8, (x, y - 0.3, z), 10)
    blobs = []
    for _ in range(int(rng.integers(3, 6))):
        radii = crown * rng.uniform(0.45, 0.7, 3) * [1.0, 0.8, 1.0]
        blob = displaced_sphere(rng, radii, 0.2, 2)
        offset = rng.uniform(-0.5, 0.5, 3) * crown * [1.0, 0.5, 1.0]
        blobs.append(blob.apply_translation((x, y + clear + crown * 0.8, z) + offset))
    return trunk, concatenate(blobs)


def _trees(rng: np.random.Generator, terrain: Heightfield, half: float) -> list[trimesh.Trimesh]:
    """Scatter trees without crown overlap; trunks and crowns are separate objects."""
    crowns = rng.uniform(1.0, 2.6, int(rng.integers(35, 70)))
    meshes = []
    for i, x, z in scatter(rng, crowns, (half, half), 0.2):
        y, crown = float(terrain(x, z)), float(crowns[i])
        make = _conifer if rng.random() < 0.5 else _broadleaf
        trunk, leaves = make(rng, x, y, z, crown)
        meshes += [finish(trunk, label("trunk", i)), finish(leaves, label("crown", i))]
    return meshes


def _rocks(rng: np.random.Generator, terrain: Heightfield, half: float) -> list[trimesh.Trimesh]:
    """Half-buried lumpy rocks of assorted sizes."""
    meshes = []
    for i in range(int(rng.integers(12, 30))):
        x, z = rng.uniform(-half, half, 2)
        radii = rng.uniform(0.2, 1.0) * rng.uniform(0.6, 1.0, 3) * [1.0, 0.7, 1.0]
        rock = displaced_sphere(rng, radii, 0.25, 2).apply_transform(random_rotation(rng))
        rock.apply_translation((x, terrain(x, z) + radii[1] * 0.3, z))
        meshes.append(finish(rock, label("rock", i)))
    return meshes


def _logs(rng: np.random.Generator, terrain: Heightfield, half: float) -> list[trimesh.Trimesh]:
    """Fallen trunks lying on the ground."""
    meshes = []
    for i in range(int(rng.integers(2, 6))):
        x, z = rng.uniform(-half * 0.8, half * 0.8, 2)
        angle, length, radius = (
            rng.uniform(0, np.pi),
            rng.uniform(3.0, 7.0),
            rng.uniform(0.15, 0.35),
        )
        dx, dz = np.cos(angle) * length / 2, np.sin(angle) * length / 2
        ends = [(x - dx, z - dz), (x + dx, z + dz)]
        p0, p1 = [(ex, float(terrain(ex, ez)) + radius * 0.7, ez) for ex, ez in ends]
        meshes.append(finish(cylinder_between(p0, p1, radius, 12), label("log", i)))
    return meshes


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one forest scene from `rng`."""
    half = rng.uniform(15.0, 22.0)
    terrain = Heightfield(rng, rng.uniform(0.2, 0.45), rng.uniform(12.0, 20.0))
    meshes = [terrain.mesh(half + 3, 48)]
    meshes += _trees(rng, terrain, half)
    meshes += _rocks(rng, terrain, half)
    meshes += _logs(rng, terrain, half)
    return meshes
