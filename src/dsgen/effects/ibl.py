"""Image-based lighting (paper Sec. 5): one fixed environment map reflected through the Phong BRDF
of the visible point, unshadowed (incoming light is taken as unblocked, as in the paper).

Each sample draws one direction from the environment map and one from the Phong lobes and
combines them with the power heuristic (multiple importance sampling), so that both sharp
lights in the map and glossy lobes converge.
"""

from __future__ import annotations

from dataclasses import dataclass

from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext
from dsgen.scene import envmaps


@dataclass(frozen=True)
class IBLParams:
    envmap: str = "studio"
    """Built-in map name (sky, studio) or a path to an equirectangular .exr / .hdr."""

    def __post_init__(self):
        envmaps.resolve(self.envmap)


def ibl_radiance(rs, table, env):
    """Radiance function for `film.estimate`: MIS estimate of the unshadowed Phong IBL."""
    import drjit as dr

    from dsgen.render.shading import mis_weight, phong, phong_pdf, phong_sample, primary_hit

    def radiance(ray, sampler):
        si, hit, n = primary_hit(rs.mi_scene, ray)
        wo = -ray.d
        mat = table.lookup(rs.object_index(si), si.p, si.n, hit)

        def weighted(wi, pdf_own, pdf_other):
            cos = dr.dot(n, wi)
            f, _ = phong(mat, n, wi, wo)
            w = mis_weight(pdf_own, pdf_other)
            ok = hit & (cos > 0) & (pdf_own > 0)
            return dr.select(ok, env.eval(wi) * f * cos * w / pdf_own, 0.0)

        wi_e, pdf_e = env.sample(sampler.next_2d(hit), hit)
        from_env = weighted(wi_e, pdf_e, phong_pdf(mat, n, wo, wi_e))
        wi_b = phong_sample(mat, n, wo, sampler.next_1d(hit), sampler.next_2d(hit))
        pdf_b = phong_pdf(mat, n, wo, wi_b)
        from_bsdf = weighted(wi_b, pdf_b, env.pdf(wi_b, hit))
        return from_env + from_bsdf

    return radiance


def make_renderer(params: IBLParams):
    from dsgen.render.environment import Environment
    from dsgen.render.film import estimate

    env = Environment.from_name(params.envmap)

    def render(ctx: ViewContext) -> EffectOutput:
        radiance = ibl_radiance(ctx.rs, ctx.table, env)
        return EffectOutput(estimate(ctx.view.camera, radiance, ctx.spp, ctx.view.seed))

    return render


SPEC = EffectSpec(
    name="ibl",
    description="image-based lighting: a fixed environment map through Phong, unshadowed",
    inputs=("Nw", "Cw", "Rdiff", "Rspec", "Rgloss"),
    reference="RGB",
    mono=False,
    u0=300,
    levels=1,
    kernel=1,
    params=IBLParams,
    make_renderer=make_renderer,
    bakes_environment=True,
)
