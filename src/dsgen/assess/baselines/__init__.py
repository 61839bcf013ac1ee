"""The baseline table: classic screen-space shaders, one module per method, listed by hand."""

from __future__ import annotations

from dsgen.assess.baselines import (
    dof,
    fxaa,
    gtao,
    hbao,
    ibl,
    mb,
    multi,
    ssao,
    ssdo,
    ssgi,
    sss,
    trivial,
)
from dsgen.assess.baselines.base import BaselineSpec, Frame

BASELINES: dict[str, BaselineSpec] = {
    spec.name: spec
    for spec in (
        trivial.SPEC,
        gtao.SPEC,
        hbao.SPEC,
        ssao.SPEC,
        ssgi.SPEC,
        ssdo.SPEC,
        ibl.SPEC,
        dof.SPEC,
        mb.SPEC,
        multi.SPEC,
        sss.SPEC,
        fxaa.SPEC,
    )
}


def get_baseline(name: str) -> BaselineSpec:
    """The method called `name`; unknown names raise a ValueError listing the known ones."""
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; known: {', '.join(BASELINES)}")
    return BASELINES[name]


def for_effect(effect: str) -> list[BaselineSpec]:
    """The methods that approximate `effect`'s reference ('trivial' serves every effect)."""
    return [s for s in BASELINES.values() if s.effect in (effect, "*")]


__all__ = ["BASELINES", "BaselineSpec", "Frame", "for_effect", "get_baseline"]
