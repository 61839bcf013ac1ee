"""Directional occlusion (paper Sec. 5): AO whose unblocked directions bring the radiance of one
fixed environment map, (1/pi) integral of V(w) Le(w) cos dw within a world-space radius. RGB.

Estimated with AO's cosine-distributed rays and rays importance-sampled from the map, combined by
the power heuristic: an unbiased estimate of the same integral with far less noise from a sun.

The estimator is the `dsgen_do` integrator's (`render/integrators/do.py`), which runs on any
Mitsuba scene too.
"""

from __future__ import annotations

from dataclasses import dataclass

from dsgen import defaults
from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext
from dsgen.scene import envmaps


@dataclass(frozen=True)
class DOParams:
    radius: float = defaults.AO_RADIUS
    """Occluders farther than this along a ray do not count, metres (world space)."""
    envmap: str = defaults.DO_ENVMAP
    """Built-in map name (sky, studio) or a path to an equirectangular .exr / .hdr."""

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0 metres, got {self.radius}")
        envmaps.resolve(self.envmap)


def make_renderer(params: DOParams):
    """do references with the `dsgen_do` kernel."""
    from dsgen.render.environment import Environment
    from dsgen.render.integrators.do import do_radiance

    env = Environment.from_name(params.envmap)

    def render(ctx: ViewContext) -> EffectOutput:
        image, error = ctx.estimate(do_radiance(ctx.rs.mi_scene, env, params.radius))
        return EffectOutput(image, stderr=error)

    return render


SPEC = EffectSpec(
    name="do",
    description="directional occlusion: AO rays bringing a fixed environment map's radiance",
    inputs=("Nw", "Ns", "Ps"),
    reference="RGB",
    mono=False,
    params=DOParams,
    make_renderer=make_renderer,
    bakes_environment=True,
)
