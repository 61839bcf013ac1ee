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


SAMPLERS = ("sobol", "independent")
"""How references draw a pixel's samples (`render/sampler.py`), the default first: Owen-scrambled
Sobol points, or Mitsuba's `independent` white noise (kept for comparison)."""

NOISE_REPLICATES = 4
"""Independently scrambled replicates a `--noise` reference is the mean of: their spread is an
unbiased estimate of its standard error (the spread of one point set's samples overstates a
low-discrepancy estimate's)."""


def replicate_seed(seed: int, replicate: int) -> int:
    """The renderer seed of one replicate of a view's reference (32 bits)."""
    return zlib.crc32(f"{seed}/{replicate}".encode())


def check_sampler(name: str) -> str:
    """`name` if it is a known sampler, else a ValueError listing them."""
    if name not in SAMPLERS:
        raise ValueError(
            f"--sampler {name!r} is not a sampler; expected one of: {', '.join(SAMPLERS)}"
        )
    return name
