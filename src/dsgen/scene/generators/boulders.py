"""Boulders: clusters of displaced rocks and scattered stones on rugged heightfield terrain."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import Heightfield, displaced_sphere, finish, label, random_rotation, yaw


def _boulder(
    rng: np.random.Generator, terrain: Heightfield, x: float, z: float, size: float
) -> trimesh.Trimesh:
    """One lumpy rock resting partly sunk into the terrain at (x, z)."""
    radii = size * rng.uniform(0.6, 1.0, 3) * [1.0, rng.uniform(0.5, 0.9), 1.0]
    detail = 3 if size > 0.8 else 2
    rock = displaced_sphere(rng, radii, rng.uniform(0.1, 0.25), detail)
    tilt = random_rotation(rng) if size < 0.8 else yaw(rng.uniform(0, 2 * np.pi))
    rock.apply_transform(tilt)
    ground = float(terrain(x, z))
    sink = rng.uniform(0.15, 0.45) * (rock.bounds[1, 1] - rock.bounds[0, 1])
    return rock.apply_translation((x, ground - rock.bounds[0, 1] - sink, z))


def _clusters(rng: np.random.Generator, terrain: Heightfield, half: float) -> list[trimesh.Trimesh]:
    """Groups of touching boulders around random centres; sizes shrink away from the centre."""
    rocks = []
    for _ in range(int(rng.integers(5, 10))):
        cx, cz = rng.uniform(-half * 0.75, half * 0.75, 2)
        base = rng.uniform(1.0, 3.0)
        for k in range(int(rng.integers(3, 9))):
            size = base * rng.uniform(0.6, 1.2) / (1 + 0.3 * k)
            angle, dist = rng.uniform(0, 2 * np.pi), (0.4 + 0.7 * k) * base * rng.uniform(0.6, 1.1)
            x, z = np.clip((cx + dist * np.cos(angle), cz + dist * np.sin(angle)), -half, half)
            rocks.append(_boulder(rng, terrain, float(x), float(z), size))
    return rocks


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one boulder field from `rng`."""
    half = rng.uniform(10.0, 16.0)
    terrain = Heightfield(rng, rng.uniform(0.4, 0.7), rng.uniform(8.0, 14.0))
    meshes = [terrain.mesh(half + 2, 72)]
    rocks = _clusters(rng, terrain, half)
    for _ in range(int(rng.integers(30, 60))):
        x, z = rng.uniform(-half, half, 2)
        rocks.append(_boulder(rng, terrain, x, z, rng.uniform(0.1, 0.7)))
    meshes += [finish(rock, label("boulder", i)) for i, rock in enumerate(rocks)]
    return meshes
