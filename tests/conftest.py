"""Shared fixtures: the renderer variant once per session, and small analytic scenes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dsgen.scene.model import Scene, SceneObject


def box(size, center, name: str) -> SceneObject:
    """An axis-aligned box object (outward-wound triangles)."""
    m = trimesh.creation.box(size)
    m.apply_translation(center)
    return SceneObject(name, np.asarray(m.vertices, float), np.asarray(m.faces))


def floor_and_wall(d: float) -> Scene:
    """A large floor with its top at y = 0 and a tall wall whose face is the plane x = d."""
    return Scene(
        "floor_wall",
        "train",
        [
            box((400, 1, 400), (0, -0.5, 0), "floor"),
            box((1, 400, 400), (d + 0.5, 0, 0), "wall"),
        ],
    )


def open_plane() -> Scene:
    return Scene("plane", "train", [box((400, 1, 400), (0, -0.5, 0), "floor")])


@pytest.fixture(scope="session")
def mi():
    """Mitsuba with dsgen's variant set (llvm_ad_rgb here) and dsgen's plugins registered."""
    from dsgen import backend

    backend.variant()
    import mitsuba

    import dsgen.render.integrators.ao  # noqa: F401

    return mitsuba
