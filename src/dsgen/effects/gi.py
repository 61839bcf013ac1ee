"""Diffuse indirect light, one bounce (paper Sec. 5), radius-limited, in world space.

The reference is the indirect irradiance over pi at each visible point x: the mean over
cosine-distributed directions from x of the diffuse direct light Ldiff leaving the point y that
the ray hits within `radius` (0 where it hits nothing). It is stored before multiplication with
x's albedo: the one-bounce image is L + Rdiff * reference.
"""

from __future__ import annotations

from dataclasses import dataclass

from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext


@dataclass(frozen=True)
class GIParams:
    radius: float = 2.0
    """Bounce rays longer than this (metres, world space) bring no light."""

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0 metres, got {self.radius}")


def make_renderer(params: GIParams):
    import drjit as dr
    import mitsuba as mi

    from dsgen.render import jit
    from dsgen.render.film import estimate
    from dsgen.render.shading import direct_light, facing, primary_hit

    def render(ctx: ViewContext) -> EffectOutput:
        scene, table, light = ctx.rs.mi_scene, ctx.table, ctx.view.light
        position, intensity = jit.point(light.position), jit.color(light.intensity)

        def radiance(ray, sampler):
            si, hit, n = primary_hit(scene, ray)
            d = mi.Frame3f(n).to_world(mi.warp.square_to_cosine_hemisphere(sampler.next_2d()))
            bounce = si.spawn_ray(d)
            bounce.maxt = jit.scalar(params.radius)
            sy = scene.ray_intersect(bounce, hit)
            found = hit & sy.is_valid()
            ny = facing(sy.sh_frame.n, -d)
            mat = table.lookup(ctx.rs.object_index(sy), sy.p, sy.n, found)
            _, Ldiff = direct_light(scene, sy, ny, -d, mat, position, intensity, found)
            return dr.select(found, Ldiff, 0.0)

        image = estimate(ctx.view.camera, radiance, ctx.spp, ctx.view.seed)
        return EffectOutput(image, params={"radius": params.radius})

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
