"""Where every random number of a data set comes from: (seed, scene, view index), nothing else, so
that any task in any process renders the same bytes."""

from __future__ import annotations

import zlib

import numpy as np


def scene_key(name: str) -> int:
    """A stable 32-bit number for a scene name, one input of every per-view seed."""
    return zlib.crc32(name.encode())


def view_rng(seed: int, scene: str, index: int) -> np.random.Generator:
    """The one RNG of a view."""
    return np.random.default_rng([seed, scene_key(scene), index])


def effect_rng(seed: int, scene: str, index: int) -> np.random.Generator:
    """The effect's own RNG for a view: separate from the view's, so that every effect sees the
    same cameras and lights for the same (seed, scene, index)."""
    return np.random.default_rng([seed, scene_key(scene), index, 1])
