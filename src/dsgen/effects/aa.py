"""Anti-aliasing (paper Sec. 5): the inputs point-sampled at pixel centres, the reference
supersampled on a k x k grid inside each pixel (paper: 8x) and box filtered."""

from __future__ import annotations

from dataclasses import dataclass

from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext


@dataclass(frozen=True)
class AAParams:
    factor: int = 8
    """Samples per pixel along each axis; the reference averages factor^2 of them."""

    def __post_init__(self):
        if not 1 <= self.factor <= 32:
            raise ValueError(f"factor must be in [1, 32] samples per axis, got {self.factor}")


def make_renderer(params: AAParams):
    """Direct light averaged over a regular sub-pixel grid: deterministic; --spp is unused."""
    from dsgen.render.estimate import estimate
    from dsgen.render.shading import shade

    def render(ctx: ViewContext) -> EffectOutput:
        radiance = shade(ctx.rs, ctx.table, ctx.view.light)
        spp = params.factor**2
        scene = ctx.rs.mi_scene
        image = estimate(ctx.view.camera, scene, radiance, spp, ctx.view.seed, subpixel="grid")
        return EffectOutput(image, params={"supersampling": spp})

    return render


SPEC = EffectSpec(
    name="aa",
    description="anti-aliasing: direct light supersampled 8x8 per pixel, box filtered",
    inputs=("Ds", "L"),
    reference="RGB",
    mono=True,
    u0=8,
    levels=1,
    kernel=5,
    spp=64,
    test_spp=64,
    params=AAParams,
    make_renderer=make_renderer,
    texture_prob=1.0,
)
