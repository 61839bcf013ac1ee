"""Ambient occlusion (paper Sec. 5): ray traced, fixed world-space radius, cosine weighted."""

from __future__ import annotations

from dataclasses import dataclass

from dsgen import defaults
from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext

WEIGHTINGS = ("cosine", "uniform")


@dataclass(frozen=True)
class AOParams:
    radius: float = defaults.AO_RADIUS
    """Occluders farther than this along a ray do not count, metres (world space)."""
    weighting: str = defaults.AO_WEIGHTING
    """'cosine' (cosine-weighted AO) or 'uniform' (fraction of unblocked directions)."""

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"--ao-radius must be > 0, got {self.radius}")
        if self.weighting not in WEIGHTINGS:
            raise ValueError(
                f"unknown weighting {self.weighting!r}; known: {', '.join(WEIGHTINGS)}"
            )


def make_renderer(params: AOParams):
    """AO references with the `dsgen_ao` kernel at the G-buffer's pixel centres."""
    from dsgen.render.integrators.ao import ao_radiance

    cosine = params.weighting == "cosine"

    def render(ctx: ViewContext) -> EffectOutput:
        image, error = ctx.estimate(ao_radiance(ctx.rs.mi_scene, params.radius, cosine))
        return EffectOutput(image[..., :1], stderr=None if error is None else error[..., :1])

    return render


SPEC = EffectSpec(
    name="ao",
    description="ambient occlusion, ray traced in world space with a fixed radius",
    inputs=("Ns", "Ps"),
    reference="AO",
    mono=True,
    u0=8,
    levels=6,
    resolution=512,
    spp=64,
    test_spp=256,
    params=AOParams,
    make_renderer=make_renderer,
)
