"""The effect table: one module per effect, listed here by hand."""

from __future__ import annotations

from dsgen.effects import aa, ao, dof, gi, ibl, mb, multi, rs, sss
from dsgen.effects import do as do_
from dsgen.effects.base import EffectSpec

EFFECTS: dict[str, EffectSpec] = {
    spec.name: spec
    for spec in (
        ao.SPEC,
        gi.SPEC,
        dof.SPEC,
        mb.SPEC,
        sss.SPEC,
        aa.SPEC,
        multi.SPEC,
        ibl.SPEC,
        do_.SPEC,
        rs.SPEC,
    )
}
RENDERED = {name: spec for name, spec in EFFECTS.items() if not spec.captured}
"""The effects `dsgen render` renders (rs is captured: `dsgen ingest`)."""


def get_effect(name: str) -> EffectSpec:
    """The effect called `name`; unknown names raise a ValueError listing the known ones."""
    if name not in EFFECTS:
        raise ValueError(f"unknown effect {name!r}; known: {', '.join(EFFECTS)}")
    return EFFECTS[name]
