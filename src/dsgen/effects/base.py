"""What every effect declares: its Table 1 row, its parameters and how to render its reference.

Effect modules import no renderer at module level, so the trainer can read the table cheaply;
`make_reference` imports the renderer when a render actually starts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

ReferenceFn = Callable[[Any, Any, int], np.ndarray]
"""(RenderScene, View, spp) -> (H, W, C) float32 reference image."""


@dataclass(frozen=True)
class EffectSpec:
    """One screen-space effect: inputs, reference, network shape (paper Table 1) and defaults."""

    name: str
    description: str
    inputs: tuple[str, ...]
    """Attribute names the network reads (schema names), in channel order."""
    reference: str
    """Schema name of the reference buffer."""
    mono: bool
    u0: int
    levels: int
    kernel: int
    resolution: int
    """Default image size (square), pixels."""
    spp: int
    """Default samples per pixel of train and val references."""
    test_spp: int
    """Default samples per pixel of test references (noise-free)."""
    params: type
    """Frozen dataclass of the effect's parameters, each field with a default."""
    make_reference: Callable[[Any], ReferenceFn]
    """params -> reference renderer; imports the renderer side."""
    bakes_environment: bool = False
    """True for effects whose reference bakes a fixed environment map (flips are refused)."""
