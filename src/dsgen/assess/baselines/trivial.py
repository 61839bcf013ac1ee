"""The trivial baseline: the input's own shading (L) where the effect reads it, else a constant
image (by default the mean of the split's references, filled in by the scorer)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.effects import get_effect
from dsgen.schema import REFERENCES
from dsgen.storage.manifest import Manifest


@dataclass(frozen=True)
class TrivialParams:
    value: float = 0.0
    """The constant image's value where the effect has no L input."""
    channels: int = 1
    """Channels of the constant image (the reference's)."""
    light: bool = False
    """Return the input L (set for effects whose network reads L; a data set storing all
    buffers has L for ao too, which is no input of its network)."""


def shade(frame: Frame, p: TrivialParams) -> torch.Tensor:
    if p.light:
        return frame["L"][:, : p.channels].clone()
    b, h, w = frame.shape
    return torch.full((b, p.channels, h, w), p.value, device=frame.device)


def data_defaults(meta: Manifest) -> dict:
    """The reference's channel count; L exactly where the effect's network reads it."""
    channels = REFERENCES[meta.reference_name].channels
    return {"channels": channels, "light": "L" in get_effect(meta.effect).inputs}


SPEC = BaselineSpec(
    name="trivial",
    effect="*",
    citation="-",
    description="the input's own direct light L, or a constant image (the references' mean)",
    params=TrivialParams,
    shade=shade,
    reads=(),
    data_defaults=data_defaults,
)
