"""Anti-aliasing (paper Sec. 5): the inputs point-sampled at pixel centres, the reference
supersampled with k^2 points inside each pixel (paper: 8x per axis) and box filtered."""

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


def samples(params: AAParams) -> int:
    """Samples per pixel: factor^2."""
    return params.factor**2


def make_renderer(params: AAParams):
    """Direct light averaged over factor^2 points inside each pixel, drawn by the sampler (a
    sobol net beat the regular grid it replaced: 0.6 against 1.0 thousandths RMSE on room at
    64 spp, equal on courtyard, `bench/bench_sampler.py`); --spp is unused."""
    from dsgen.render.shading import shade

    def render(ctx: ViewContext) -> EffectOutput:
        radiance = shade(ctx.rs, ctx.table, ctx.view.light)
        spp = samples(params)
        image, error = ctx.estimate(radiance, jitter=True, spp=spp)
        return EffectOutput(image, params={"supersampling": spp}, stderr=error)

    return render


SPEC = EffectSpec(
    name="aa",
    description="anti-aliasing: direct light supersampled 64x per pixel, box filtered",
    inputs=("Ds", "L"),
    reference="RGB",
    mono=True,
    u0=8,
    levels=1,
    kernel=5,
    spp=64,
    test_spp=64,
    params=AAParams,
    samples=samples,
    make_renderer=make_renderer,
    texture_prob=1.0,
)
