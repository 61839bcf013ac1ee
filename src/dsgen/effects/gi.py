"""Diffuse indirect light, one bounce (paper Sec. 5), radius-limited, in world space.

The reference is the indirect irradiance over pi at each visible point x: the mean over
cosine-distributed directions from x of the diffuse direct light Ldiff leaving the point y that
the ray hits within `radius` (0 where it hits nothing). It is stored before multiplication with
x's albedo: the one-bounce image is L + Rdiff * reference.

The estimator is the `dsgen_gi` integrator's (`render/integrators/gi.py`), which runs on any
Mitsuba scene too.
"""

from __future__ import annotations

from dataclasses import dataclass

from dsgen import defaults
from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext


@dataclass(frozen=True)
class GIParams:
    radius: float = defaults.GI_RADIUS
    """Bounce rays longer than this (metres, world space) bring no light."""

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0 metres, got {self.radius}")


def make_renderer(params: GIParams):
    """gi references with the `dsgen_gi` kernel on the view's materials and light."""
    from dsgen.render.integrators.gi import gi_radiance
    from dsgen.render.materials import view_materials
    from dsgen.render.shading import point_light

    def render(ctx: ViewContext) -> EffectOutput:
        materials = view_materials(ctx.rs, ctx.table)
        light = point_light(ctx.view.light)
        image, error = ctx.estimate(gi_radiance(ctx.rs.mi_scene, materials, *light, params.radius))
        return EffectOutput(image, params={"radius": params.radius}, stderr=error)

    return render


SPEC = EffectSpec(
    name="gi",
    description="one diffuse indirect bounce within a world-space radius (before albedo)",
    inputs=("Ns", "Ps", "Ldiff"),
    reference="RGB",
    mono=True,
    params=GIParams,
    make_renderer=make_renderer,
)
