"""Directional occlusion (paper Sec. 5): AO whose unblocked directions bring the radiance of one
fixed environment map, (1/pi) integral of V(w) Le(w) cos dw within a world-space radius. RGB.

Estimated with AO's cosine-distributed rays and rays importance-sampled from the map, combined by
the power heuristic: an unbiased estimate of the same integral with far less noise from a sun."""

from __future__ import annotations

from dataclasses import dataclass

from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext
from dsgen.scene import envmaps


@dataclass(frozen=True)
class DOParams:
    radius: float = 1.0
    """Occluders farther than this along a ray do not count, metres (world space)."""
    envmap: str = "sky"
    """Built-in map name (sky, studio) or a path to an equirectangular .exr / .hdr."""

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0 metres, got {self.radius}")
        envmaps.resolve(self.envmap)


def make_renderer(params: DOParams):
    import drjit as dr
    import mitsuba as mi

    from dsgen.render import jit
    from dsgen.render.environment import Environment
    from dsgen.render.film import estimate
    from dsgen.render.shading import mis_weight, primary_hit

    env = Environment.from_name(params.envmap)

    def render(ctx: ViewContext) -> EffectOutput:
        scene = ctx.rs.mi_scene

        def radiance(ray, sampler):
            si, hit, n = primary_hit(scene, ray)

            def seen(d, pdf_own, pdf_other, active):
                """Le(d) cos / pi / pdf_own, power-heuristic weighted, if d escapes `radius`."""
                cos = dr.dot(n, d)
                active &= cos > 0
                ray_d = si.spawn_ray(d)
                ray_d.maxt = jit.scalar(params.radius)
                free = active & ~scene.ray_test(ray_d, active)
                w = mis_weight(pdf_own, pdf_other)
                return dr.select(free, env.eval(d) * cos * dr.inv_pi * w / pdf_own, 0.0)

            # Two strategies, combined: cosine-distributed rays (AO's) and rays towards bright
            # parts of the map, so that a small sun does not turn into fireflies.
            local = mi.warp.square_to_cosine_hemisphere(sampler.next_2d(hit))
            d_cos = mi.Frame3f(n).to_world(local)
            pdf_cos = dr.maximum(dr.dot(n, d_cos), 0.0) * dr.inv_pi
            d_env, pdf_env = env.sample(sampler.next_2d(hit), hit)
            pdf_env_cos = dr.maximum(dr.dot(n, d_env), 0.0) * dr.inv_pi
            return seen(d_cos, pdf_cos, env.pdf(d_cos, hit), hit) + seen(
                d_env, pdf_env, pdf_env_cos, hit & (pdf_env > 0)
            )

        return EffectOutput(estimate(ctx.view.camera, radiance, ctx.spp, ctx.view.seed))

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
