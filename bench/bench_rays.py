"""References against the unique-ray limit: per effect, the reference's time beside raw Mitsuba
casting of only the rays it needs (one primary ray per pixel, the secondary rays per sample),
side by side in one run on courtyard at 256 x 256.

ao: primary per pixel + 1 occlusion ray per sample; do: + 2 (cosine and map-sampled directions);
gi: + a bounce intersection and the shadow ray from its hit; ibl needs no ray per sample (its
raw limit is the primary pass alone). The raw rays are the reference's own (same directions,
lengths and masks) and run through `estimate` like the reference (same lanes, same sample
loop), so the ratio is what shading costs on top of the rays.
"""

from __future__ import annotations

import numpy as np
from bench_ao import best_of, header

from dsgen import backend

SPP = {"ao": 64, "do": 256, "gi": 256, "ibl": 256}


def main() -> None:
    backend.variant()
    import drjit as dr
    import mitsuba as mi

    from dsgen.effects import EFFECTS
    from dsgen.effects.ao import AOParams
    from dsgen.effects.base import ViewContext, make_params
    from dsgen.effects.do import DOParams
    from dsgen.effects.gi import GIParams
    from dsgen.render import jit
    from dsgen.render.attributes import render_attributes
    from dsgen.render.environment import Environment
    from dsgen.render.estimate import estimate
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.render.shading import Radiance, first_hit, shading_normal
    from dsgen.scene import recipe, textures
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    header("bench_rays: references vs raw casting of their unique rays, courtyard 256 x 256")
    scene = recipe.load(recipe.builtin_recipes()["courtyard"])
    rs = RenderScene(scene)
    pool = textures.procedural_pool(8)
    config = ViewConfig(width=256, height=256, textures=8)
    view = sample_view(scene, 0, 0, config, rs.probe, SurfaceSampler(scene))
    table = MaterialTable(view.materials, rs.origins, TexturePool(pool))
    attrs = render_attributes(rs, view.camera, view.light, table)
    light = mi.Point3f(*view.light.position)

    env = Environment.from_name(DOParams().envmap)
    radius = {"ao": AOParams().radius, "do": DOParams().radius, "gi": GIParams().radius}

    def rays_only(effect: str) -> Radiance:
        """The rays the effect's reference traces from the shared first hit, in the same
        directions and lengths, and nothing else: ao's cosine ray; do's cosine ray and its
        map-sampled ray where that is above the surface; gi's bounce and, where the light is
        above the bounce point, its shadow ray. Run by `estimate` as the reference is (same
        lanes, same loop, misses skipped)."""

        def sample(first, sampler):
            si, hit, n = first
            reach = jit.scalar(radius.get(effect, 1.0))

            def escapes(d, active):
                ray = si.spawn_ray(d)
                ray.maxt = reach
                return dr.select(rs.mi_scene.ray_test(ray, active), 0.0, 1.0)

            def cosine():
                local = mi.warp.square_to_cosine_hemisphere(sampler.next_2d(hit))
                return mi.Frame3f(n).to_world(local)

            out = mi.Float(0.0)
            if effect in ("ao", "do"):
                out += escapes(cosine(), hit)
            if effect == "do":
                d, pdf, _ = env.sample(sampler.next_2d(hit), hit)
                out += escapes(d, hit & (pdf > 0) & (dr.dot(n, d) > 0))
            if effect == "gi":
                d = cosine()
                bounce = si.spawn_ray(d)
                bounce.maxt = reach
                sy = rs.mi_scene.ray_intersect(bounce, hit)
                up = hit & sy.is_valid() & (dr.dot(shading_normal(sy, -d), light - sy.p) > 0)
                out += dr.select(rs.mi_scene.ray_test(sy.spawn_ray_to(light), up), 0.0, 1.0)
            return mi.Color3f(out)

        return Radiance(first_hit, sample, miss=0.0)

    print(f"{'effect':<6} {'spp':>4} {'reference s':>12} {'unique rays s':>14} {'ratio':>6}")
    for effect, spp in SPP.items():
        spec = EFFECTS[effect]
        renderer = spec.make_renderer(make_params(spec, {}))
        ctx = ViewContext(rs, view, table, attrs, spp, np.random.default_rng(0))
        t_ref = best_of(lambda: renderer(ctx), 3)  # noqa: B023  (timed now, in this iteration)
        raw = rays_only(effect)
        t_raw = best_of(lambda: estimate(view.camera, rs.mi_scene, raw, spp, 0), 3)  # noqa: B023
        print(
            f"{effect:<6} {spp:>4} {t_ref:>12.3f} {t_raw:>14.3f} {t_ref / t_raw:>6.2f}", flush=True
        )


if __name__ == "__main__":
    main()
