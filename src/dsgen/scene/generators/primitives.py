"""Primitive field: randomly scaled and rotated boxes, spheres, cylinders, cones, capsules, tori."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import finish, ground_slab, label, random_rotation, scatter


def _shape(rng: np.random.Generator, kind: str) -> trimesh.Trimesh:
    """Unit-sized primitive of `kind` centred at the origin (radius or half-size about 0.5)."""
    creation = trimesh.creation
    if kind == "box":
        return creation.box((1.0, 1.0, 1.0))
    if kind == "sphere":
        return creation.icosphere(subdivisions=2, radius=0.5)
    if kind == "cylinder":
        return creation.cylinder(0.5, rng.uniform(0.5, 1.5), sections=24)
    if kind == "cone":
        return creation.cone(0.5, rng.uniform(0.6, 1.4), sections=24).apply_translation(
            (0, 0, -0.4)
        )
    if kind == "capsule":
        return creation.capsule(rng.uniform(0.4, 1.2), 0.3, count=[12, 12])
    return creation.torus(0.38, rng.uniform(0.08, 0.16), 24, 12)


KINDS = ("box", "sphere", "cylinder", "cone", "capsule", "torus")


def _primitive(rng: np.random.Generator, size: float) -> tuple[str, trimesh.Trimesh]:
    """A random primitive scaled to about `size` metres, rotated, with its base on y = 0."""
    kind = KINDS[int(rng.integers(0, len(KINDS)))]
    mesh = _shape(rng, kind)
    mesh.apply_scale(size)
    stretch = np.diag([*rng.uniform(0.6, 1.4, 3), 1.0])
    mesh.apply_transform(random_rotation(rng) @ stretch)
    return kind, mesh.apply_translation((0.0, -mesh.bounds[0, 1], 0.0))


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one primitive field from `rng`: non-overlapping footprints, some shapes stacked."""
    half = rng.uniform(10.0, 18.0)
    meshes = [ground_slab(2 * half + 4, 2 * half + 4)]
    shapes = [_primitive(rng, size) for size in rng.uniform(0.4, 2.5, int(rng.integers(60, 140)))]
    radii = [float(np.hypot(m.vertices[:, 0], m.vertices[:, 2]).max()) for _, m in shapes]
    for i, x, z in scatter(rng, radii, (half, half), 0.1):
        kind, mesh = shapes[i]
        sink = rng.uniform(0.0, 0.1) * mesh.bounds[1, 1]
        meshes.append(finish(mesh.apply_translation((x, -sink, z)), label(kind, i)))
        if rng.random() < 0.15:
            top_kind, top = _primitive(rng, radii[i] * rng.uniform(0.4, 0.8))
            top.apply_translation((x, mesh.bounds[1, 1] * 0.95, z))
            meshes.append(finish(top, label(top_kind, len(shapes) + i)))
    return meshes
