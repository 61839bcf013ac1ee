"""References against the unique-ray limit: per effect, the reference's time beside raw Mitsuba
casting of only the rays it needs (one primary ray per pixel, the secondary rays per sample),
side by side in one run on courtyard at 256 x 256.

ao: primary per pixel + 1 occlusion ray per sample; do: + 2 (cosine and map-sampled directions);
gi: + a bounce intersection and the shadow ray from its hit; ibl needs no ray per sample (its
raw limit is the primary pass alone). The raw rays are the reference's own (same directions,
lengths and masks) and run through `estimate` like the reference (same lanes, same sample
loop), so the ratio is what shading costs on top of the rays.

A second limit adds the reads the integrand cannot do without, with no weighting around them:
do's map radiance (and density) along each ray that escapes, gi's bounce-point material where
the light reaches it, ibl's map along its two directions and its lobe draw. What the reference
takes beyond that is its own arithmetic (MIS weights, BRDF values).
"""

from __future__ import annotations

import numpy as np
from bench_ao import best_of, courtyard_view, header

from dsgen import backend

SPP = {"ao": 64, "do": 256, "gi": 256, "ibl": 256}
ROUNDS = 5


def main() -> None:
    backend.variant()
    import drjit as dr
    import mitsuba as mi

    from dsgen.effects import EFFECTS
    from dsgen.effects.ao import AOParams
    from dsgen.effects.base import ViewContext, make_params
    from dsgen.effects.do import DOParams
    from dsgen.effects.gi import GIParams
    from dsgen.effects.ibl import IBLParams
    from dsgen.render import jit
    from dsgen.render.environment import Environment
    from dsgen.render.estimate import estimate
    from dsgen.render.materials import view_materials
    from dsgen.render.shading import Radiance, first_hit, phong_sample, shading_normal

    header("bench_rays: references vs raw casting of their unique rays, courtyard 256 x 256")
    rs, view, table, attrs = courtyard_view()
    light = mi.Point3f(*view.light.position)

    env = {"do": Environment.from_name(DOParams().envmap)}
    env["ibl"] = Environment.from_name(IBLParams().envmap)
    radius = {"ao": AOParams().radius, "do": DOParams().radius, "gi": GIParams().radius}

    material_at = view_materials(rs, table)

    def rays_only(effect: str, reads: bool) -> Radiance:
        """The rays the effect's reference traces from the shared first hit, in the same
        directions and lengths: ao's cosine ray; do's cosine ray and its map-sampled ray where
        that is above the surface; gi's bounce and, where the light is above the bounce point,
        its shadow ray. With `reads`, also what the integrand reads along them. Run by
        `estimate` as the reference is (same lanes, same loop, misses skipped)."""

        def at_hit(ray, first):
            si, hit, n = first_hit(ray, first)
            if effect == "ibl":
                return si, hit, n, -ray.d, material_at(first[0], hit)
            return si, hit, n

        def sample(state, sampler):
            si, hit, n = state[:3]
            reach = jit.scalar(radius.get(effect, 1.0))

            def escapes(d, active):
                ray = si.spawn_ray(d)
                ray.maxt = reach
                return active & ~rs.mi_scene.ray_test(ray, active)

            def cosine():
                local = mi.warp.square_to_cosine_hemisphere(sampler.next_2d(hit))
                return mi.Frame3f(n).to_world(local)

            out = mi.Color3f(0.0)
            if effect in ("ao", "do"):
                d = cosine()
                free = escapes(d, hit)
                if effect == "do" and reads:
                    le, pdf = env["do"].eval_pdf(d, free)
                    out += le * pdf
                else:
                    out += dr.select(free, 1.0, 0.0)
            if effect == "do":
                d, pdf, uv = env["do"].sample(sampler.next_2d(hit), hit)
                free = escapes(d, hit & (pdf > 0) & (dr.dot(n, d) > 0))
                out += env["do"].lookup(uv, free) * pdf if reads else dr.select(free, 1.0, 0.0)
            if effect == "gi":
                d = cosine()
                bounce = si.spawn_ray(d)
                bounce.maxt = reach
                sy = rs.mi_scene.ray_intersect(bounce, hit)
                up = hit & sy.is_valid() & (dr.dot(shading_normal(sy, -d), light - sy.p) > 0)
                lit = up & ~rs.mi_scene.ray_test(sy.spawn_ray_to(light), up)
                out += material_at(sy, lit).rdiff if reads else dr.select(lit, 1.0, 0.0)
            if effect == "ibl" and reads:
                wo, mat = state[3:]
                d_e, pdf_e, uv_e = env["ibl"].sample(sampler.next_2d(hit), hit)
                d_b = phong_sample(mat, n, wo, sampler.next_2d(hit))
                le_b, pdf_b = env["ibl"].eval_pdf(d_b, hit & (dr.dot(n, d_b) > 0))
                le_e = env["ibl"].lookup(uv_e, hit & (dr.dot(n, d_e) > 0) & (pdf_e > 0))
                out += le_e * pdf_e + le_b * pdf_b
            return out

        return Radiance(at_hit, sample, miss=0.0)

    print(
        f"{'effect':<6} {'spp':>4} {'reference s':>12} {'unique rays s':>14} {'ratio':>6}"
        f" {'rays + reads s':>15} {'ratio':>6}"
    )
    for effect, spp in SPP.items():
        spec = EFFECTS[effect]
        renderer = spec.make_renderer(make_params(spec, {}))
        ctx = ViewContext(rs, view, table, attrs, spp, np.random.default_rng(0))
        raw, read = rays_only(effect, reads=False), rays_only(effect, reads=True)
        kernels = {  # timed now, in this iteration
            "reference": lambda: renderer(ctx),  # noqa: B023
            "rays": lambda: estimate(view.camera, rs.mi_scene, raw, spp, 0),  # noqa: B023
            "reads": lambda: estimate(view.camera, rs.mi_scene, read, spp, 0),  # noqa: B023
        }
        t: dict[str, list[float]] = {name: [] for name in kernels}
        for _ in range(ROUNDS):  # alternating, so that a slow spell on a shared VM hits all three
            for name, fn in kernels.items():
                t[name].append(best_of(fn, 2))
        ref, rays, reads = (min(t[name]) for name in kernels)
        print(
            f"{effect:<6} {spp:>4} {ref:>12.3f} {rays:>14.3f} {ref / rays:>6.2f}"
            f" {reads:>15.3f} {ref / reads:>6.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
