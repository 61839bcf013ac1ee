"""Depth of field (paper Sec. 5): a thin lens, reference averaged over lens samples.

Thin lens with aperture radius R (m) focused at the plane z = F (m), as Mitsuba's `thinlens`: a
point at camera depth z images to a disk of radius, in pixels,

    c(z) = R * f_px * |1/F - 1/z| = B * |Dfocal|,   B = R * f_px / F,   Dfocal = (z - F) / z,

with f_px = (W / 2) / tan(fov_x / 2). B is the CoC radius of a point at infinity (one number per
view); Dfocal is the signed distance to the focal plane relative to depth, so that the input
Dfocal * B is the signed CoC radius in pixels (negative in front of the focal plane).
Per view: F is the depth of a random visible pixel (or fixed), B is drawn from `coc`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsgen.effects.base import EffectOutput, EffectSpec, Range, ViewContext

LENS_BUFFERS = ("Dfocal", "B", "DfocalB")
"""The buffers the thin lens fills (dof, and multi through it)."""


@dataclass(frozen=True)
class DoFParams:
    coc: Range = Range(0.0, 16.0)
    """B: CoC radius in pixels of a point at infinity, per view from this range."""
    focus: str = "auto"
    """Focus distance F (m): 'auto' (depth of a random visible pixel), a number or a range."""

    def __post_init__(self):
        if self.coc.lo < 0:
            raise ValueError(f"coc must be >= 0 pixels, got {self.coc.lo}")
        if self.focus != "auto" and Range.parse(self.focus).lo <= 0:
            raise ValueError(f"focus must be 'auto' or > 0 metres, got {self.focus!r}")


def sample_lens(params: DoFParams, ctx: ViewContext) -> tuple[float, float]:
    """(F, B) of one view: focus on scene content, CoC parameter from its range."""
    depth = ctx.attributes["Ds"][..., 0][ctx.attributes["mask"][..., 0] > 0]
    if params.focus == "auto":
        F = float(depth[ctx.rng.integers(len(depth))])
    else:
        F = Range.parse(params.focus).sample(ctx.rng)
    return F, params.coc.sample(ctx.rng)


def lens_buffers(Ds: np.ndarray, mask: np.ndarray, F: float, B: float) -> dict[str, np.ndarray]:
    """Dfocal, B and DfocalB (H, W, 1) float32 from depth Ds (H, W, 1); 0 on background."""
    hit = mask > 0
    dfocal = np.where(hit, (Ds - F) / np.where(hit, Ds, 1.0), 0.0).astype(np.float32)
    b = np.where(hit, B, 0.0).astype(np.float32)
    return {"Dfocal": dfocal, "B": b, "DfocalB": dfocal * b}


def f_px(camera) -> float:
    return float(camera.K[0, 0])


def render_through_lens(ctx: ViewContext, params: DoFParams, extra=None) -> EffectOutput:
    """The direct-lit Phong image (plus an effect's `extra` term at the hit, `shading.shade`)
    through the view's lens."""
    from dsgen.render.film import ThinLens
    from dsgen.render.shading import shade

    F, B = sample_lens(params, ctx)
    R = B * F / f_px(ctx.view.camera)
    radiance = shade(ctx.rs, ctx.table, ctx.view.light, extra)
    image, error = ctx.estimate(radiance, ThinLens(R, F))
    buffers = lens_buffers(ctx.attributes["Ds"], ctx.attributes["mask"], F, B)
    info = {"focus_distance": F, "aperture_radius": R, "coc_px_at_infinity": B}
    return EffectOutput(image, buffers, info, error)


def make_renderer(params: DoFParams):
    return lambda ctx: render_through_lens(ctx, params)


SPEC = EffectSpec(
    name="dof",
    description="depth of field: thin-lens reference over lens samples of the direct light",
    inputs=("DfocalB", "Ds", "L"),
    reference="RGB",
    mono=True,
    params=DoFParams,
    make_renderer=make_renderer,
    texture_prob=1.0,
    fills=LENS_BUFFERS,
)
