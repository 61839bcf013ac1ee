"""Tests for the procedural scene generators: registry, determinism, geometry and scale."""

from __future__ import annotations

import functools
import random
import re
import sys
import time

import numpy as np
import pytest
import trimesh

from dsgen.scene.generators import GENERATORS, get_generator

TRAIN = {
    "courtyard",
    "nave",
    "room",
    "street",
    "forest",
    "boulders",
    "food",
    "vehicles",
    "warehouse",
    "primitives",
}
TEST = {"temple", "garden", "office", "scrapyard"}
INTERIORS = {"room", "nave", "warehouse", "office"}
GROUND_NAMES = ("ground", "floor")
NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@functools.cache
def scene(name: str, seed: int) -> tuple[trimesh.Trimesh, ...]:
    """Build (once per test session) the scene of generator `name` for `seed`."""
    return tuple(GENERATORS[name].build(np.random.default_rng(seed)))


def ground_of(meshes: tuple[trimesh.Trimesh, ...]) -> trimesh.Trimesh:
    """The single ground or floor object of a scene."""
    grounds = [m for m in meshes if m.metadata["name"] in GROUND_NAMES]
    assert len(grounds) == 1, [m.metadata["name"] for m in meshes]
    return grounds[0]


def scene_bounds(meshes: tuple[trimesh.Trimesh, ...]) -> np.ndarray:
    """(2, 3) bounds over all objects."""
    bounds = np.array([m.bounds for m in meshes])
    return np.array([bounds[:, 0].min(axis=0), bounds[:, 1].max(axis=0)])


def test_registry_has_exactly_the_listed_generators() -> None:
    assert {n for n, s in GENERATORS.items() if s.split == "train"} == TRAIN
    assert {n for n, s in GENERATORS.items() if s.split == "test"} == TEST
    assert len(GENERATORS) == 14
    for name, spec in GENERATORS.items():
        assert spec.name == name
        assert spec.description and "\n" not in spec.description
        assert get_generator(name) is spec


def test_unknown_generator_lists_known_names() -> None:
    with pytest.raises(ValueError, match=r"unknown generator 'nope'; known: ") as info:
        get_generator("nope")
    message = str(info.value)
    assert all(name in message for name in GENERATORS)


@pytest.mark.parametrize("name", sorted(TEST))
def test_test_split_does_not_use_train_layout_code(name: str) -> None:
    train_modules = {GENERATORS[t].build.__module__ for t in TRAIN}
    module = sys.modules[GENERATORS[name].build.__module__]
    for value in vars(module).values():
        origin = getattr(value, "__name__", None) if isinstance(value, type(sys)) else None
        origin = origin or getattr(value, "__module__", None)
        assert origin not in train_modules, (name, value)


@pytest.mark.heavy
@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_deterministic_and_independent_of_global_rng(name: str) -> None:
    np.random.seed(1)
    random.seed(1)
    first = GENERATORS[name].build(np.random.default_rng(7))
    np.random.seed(2)
    random.seed(2)
    second = GENERATORS[name].build(np.random.default_rng(7))
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        assert a.metadata["name"] == b.metadata["name"]
        assert a.vertices.tobytes() == b.vertices.tobytes()
        assert a.faces.tobytes() == b.faces.tobytes()
    other = scene(name, 8)
    same = len(other) == len(first) and all(
        a.vertices.shape == b.vertices.shape and np.array_equal(a.vertices, b.vertices)
        for a, b in zip(first, other, strict=True)
    )
    assert not same


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_build_is_fast(name: str) -> None:
    start = time.perf_counter()
    GENERATORS[name].build(np.random.default_rng(3))
    assert time.perf_counter() - start < 1.5


@pytest.mark.heavy
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_meshes_are_clean_and_named(name: str, seed: int) -> None:
    meshes = scene(name, seed)
    assert 10 <= len(meshes) <= 400
    assert 2_000 <= sum(len(m.faces) for m in meshes) <= 300_000
    names = [m.metadata.get("name") for m in meshes]
    assert len(set(names)) == len(names)
    for mesh in meshes:
        label = mesh.metadata["name"]
        assert isinstance(label, str) and NAME.match(label) and len(label) <= 32
        assert isinstance(mesh, trimesh.Trimesh) and len(mesh.faces) > 0
        assert mesh.vertices.dtype == np.float64
        assert np.isfinite(mesh.vertices).all()
        assert mesh.nondegenerate_faces().all(), label
        assert mesh.faces.max() < len(mesh.vertices)
        assert mesh.is_winding_consistent, label
        if label not in GROUND_NAMES:
            assert mesh.volume > 0, label


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_y_up_metres_with_ground(name: str, seed: int) -> None:
    meshes = scene(name, seed)
    lo, hi = scene_bounds(meshes)
    extent = hi - lo
    assert 8.0 <= np.linalg.norm(extent) <= 100.0
    assert extent[0] > extent[1] and extent[2] > extent[1]
    ground = ground_of(meshes)
    assert abs(np.median(ground.vertices[:, 1])) < 1.0
    ground_extent = np.ptp(ground.vertices, axis=0)
    assert ground_extent[0] >= 0.8 * extent[0] and ground_extent[2] >= 0.8 * extent[2]
    up = ground.face_normals[:, 1] > 0.5
    assert ground.area_faces[up].sum() >= 0.9 * ground_extent[0] * ground_extent[2]
    floor = ground.bounds[0, 1]
    assert lo[1] > -4.0
    for mesh in meshes:
        assert mesh.bounds[1, 1] > floor, mesh.metadata["name"]


def has_clear_square(meshes: tuple[trimesh.Trimesh, ...], side: float = 2.0) -> bool:
    """Whether some side x side square inside the walls is free of objects from 0.1 to 2.5 m."""
    walls = np.array([m.bounds for m in meshes if m.metadata["name"].startswith("wall")])
    lo, hi = walls[:, 0].min(axis=0)[[0, 2]], walls[:, 1].max(axis=0)[[0, 2]]
    cell = 0.25
    shape = np.ceil((hi - lo) / cell).astype(int)
    taken = np.zeros(shape, dtype=bool)
    for mesh in meshes:
        (x0, y0, z0), (x1, y1, z1) = mesh.bounds
        if mesh.metadata["name"] in GROUND_NAMES or y1 < 0.1 or y0 > 2.5:
            continue
        i0, j0 = np.floor((np.array([x0, z0]) - lo) / cell).astype(int).clip(0, shape)
        i1, j1 = np.ceil((np.array([x1, z1]) - lo) / cell).astype(int).clip(0, shape)
        taken[i0:i1, j0:j1] = True
    k = round(side / cell)
    sums = np.pad(taken.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    blocks = sums[k:, k:] - sums[:-k, k:] - sums[k:, :-k] + sums[:-k, :-k]
    return bool((blocks == 0).any())


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", sorted(INTERIORS))
def test_interiors_are_enclosed_with_room_for_cameras(name: str, seed: int) -> None:
    meshes = scene(name, seed)
    by_name = {m.metadata["name"]: m for m in meshes}
    assert sum(n.startswith("wall") for n in by_name) >= 4
    covers = [m for n, m in by_name.items() if n.startswith(("ceiling", "roof", "vault"))]
    assert covers and all(m.bounds[0, 1] >= 2.5 for m in covers)
    walls = np.array([m.bounds for n, m in by_name.items() if n.startswith("wall")])
    assert walls[:, 1, 1].min() >= 2.5
    assert has_clear_square(meshes)


def test_generated_curved_parts_are_smooth_and_edges_stay_hard():
    """Generated meshes get smooth normals with a 30-degree crease: a sphere's are radial
    within 1 degree, a cylinder's sides radial and its caps axial (the rim stays a hard edge),
    and a box stays flat shaded (no vertex normals)."""
    from dsgen.scene.meshes import from_trimeshes

    sphere = trimesh.creation.icosphere(3, 1.0)
    cylinder = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=32)
    box = trimesh.creation.box((1, 2, 3))
    s, c, b = from_trimeshes([sphere, cylinder, box], None, "test")
    assert b.normals is None
    radial = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip((s.normals * radial).sum(1), -1, 1))).max() < 1.0
    on_cap = np.isclose(np.abs(c.normals[:, 2]), 1.0)
    np.testing.assert_allclose(np.abs(c.vertices[on_cap, 2]), 1.0)  # cap normals on the caps
    side = ~on_cap
    assert np.abs(c.normals[side, 2]).max() < 1e-9  # side normals horizontal ...
    xy = c.vertices[side, :2] / np.linalg.norm(c.vertices[side, :2], axis=1, keepdims=True)
    np.testing.assert_allclose(c.normals[side, :2], xy, atol=1e-9)  # ... and radial
    assert len(c.vertices) > len(cylinder.vertices)  # rim vertices split at the crease
