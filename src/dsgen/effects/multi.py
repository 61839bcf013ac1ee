"""Multi (paper Sec. 5): ambient occlusion and depth of field at once.

Shading L + ambient * Rdiff * AO, seen through the thin lens of the dof effect. Inputs are the
union of AO's and DoF's inputs, plus Rdiff: the reference multiplies AO by the albedo (Table 1:
albedo used), which a network cannot know from the other buffers.
"""

from __future__ import annotations

from dataclasses import dataclass

from dsgen import defaults
from dsgen.effects.ao import AOParams
from dsgen.effects.base import EffectSpec, Range, ViewContext
from dsgen.effects.dof import LENS_BUFFERS, DoFParams, render_through_lens


@dataclass(frozen=True)
class MultiParams:
    coc: Range = Range(0.0, 16.0)
    """B: CoC radius in pixels of a point at infinity, per view from this range."""
    focus: str = "auto"
    """Focus distance F (m): 'auto' (depth of a random visible pixel), a number or a range."""
    radius: float = defaults.AO_RADIUS
    """AO radius, metres."""
    weighting: str = defaults.AO_WEIGHTING
    """AO weighting: 'cosine' or 'uniform'."""
    ambient: Range = Range(0.25, 0.25)
    """Ambient radiance multiplying Rdiff * AO; fixed by default, since no input carries it."""

    def __post_init__(self):
        DoFParams(self.coc, self.focus)
        AOParams(self.radius, self.weighting)
        if self.ambient.lo < 0:
            raise ValueError(f"ambient must be >= 0, got {self.ambient.lo}")


def ambient_occlusion(ambient: float, params: MultiParams, scene):
    """The multi term added at the first hit: ambient * Rdiff * (one-sample AO)."""
    from dsgen.render import jit
    from dsgen.render.integrators.ao import occlusion

    cosine = params.weighting == "cosine"

    def term(si, n, mat, sampler, hit):
        visible = occlusion(scene, si, n, sampler, params.radius, cosine, hit)
        return jit.scalar(ambient) * mat.rdiff * visible

    return term


def make_renderer(params: MultiParams):
    lens = DoFParams(params.coc, params.focus)

    def render(ctx: ViewContext):
        ambient = params.ambient.sample(ctx.rng)
        term = ambient_occlusion(ambient, params, ctx.rs.mi_scene) if ambient > 0 else None
        out = render_through_lens(ctx, lens, term)
        out.params["ambient"] = ambient
        return out

    return render


SPEC = EffectSpec(
    name="multi",
    description="AO-shaded image (L + ambient * Rdiff * AO) with depth of field",
    inputs=("Ns", "Ps", "DfocalB", "Ds", "L", "Rdiff"),
    reference="RGB",
    mono=False,
    params=MultiParams,
    make_renderer=make_renderer,
    texture_prob=1.0,
    fills=LENS_BUFFERS,
)
