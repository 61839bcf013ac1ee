"""`dsgen_do`: directional occlusion, AO whose unblocked directions bring the radiance of one fixed
environment map, (1/pi) integral of V(w) Le(w) cos dw within a world-space radius. RGB.

Parameters
----------
radius : float, default 1.0
    Occluders farther than this (metres) along a ray do not count.
envmap : string, default "sky"
    A built-in map name (sky, studio) or an equirectangular .exr / .hdr (the scene's own
    emitters are not read).

Estimated with AO's cosine-distributed rays and rays importance-sampled from the map, combined by
the power heuristic: an unbiased estimate of the same integral with far less noise from a sun.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from dsgen import defaults
from dsgen.render import jit
from dsgen.render.environment import Environment
from dsgen.render.integrators.base import ReferenceIntegrator, positive
from dsgen.render.shading import Radiance, first_hit, mis_weight


def do_radiance(scene: mi.Scene, env: Environment, radius: float) -> Radiance:
    """Radiance kernel for `estimate`: the two-strategy estimator above."""

    def sample(first, sampler):
        si, hit, n = first

        def escapes(d, active):
            """Whether the ray leaving along d gets past `radius` (above the surface only)."""
            ray_d = si.spawn_ray(d)
            ray_d.maxt = jit.scalar(radius)
            active &= dr.dot(n, d) > 0
            return active & ~scene.ray_test(ray_d, active)

        def seen(d, le, pdf_own, pdf_other, free):
            """Le cos / pi / pdf_own, power-heuristic weighted, where the ray escaped."""
            w = mis_weight(pdf_own, pdf_other)
            return dr.select(free, le * dr.dot(n, d) * dr.inv_pi * w / pdf_own, 0.0)

        # Two strategies, combined: cosine-distributed rays (AO's) and rays towards bright
        # parts of the map, so that a small sun does not turn into fireflies. The map is read
        # only along rays that escape.
        local = mi.warp.square_to_cosine_hemisphere(sampler.next_2d(hit))
        d_cos = mi.Frame3f(n).to_world(local)
        free_cos = escapes(d_cos, hit)
        pdf_cos = dr.maximum(dr.dot(n, d_cos), 0.0) * dr.inv_pi
        le_cos, pdf_env_of_cos = env.eval_pdf(d_cos, free_cos)
        d_env, pdf_env, uv_env = env.sample(sampler.next_2d(hit), hit)
        free_env = escapes(d_env, hit & (pdf_env > 0))
        pdf_cos_of_env = dr.maximum(dr.dot(n, d_env), 0.0) * dr.inv_pi
        le_env = env.lookup(uv_env, free_env)
        return seen(d_cos, le_cos, pdf_cos, pdf_env_of_cos, free_cos) + seen(
            d_env, le_env, pdf_env, pdf_cos_of_env, free_env
        )

    return Radiance(first_hit, sample, miss=0.0)


class DOIntegrator(ReferenceIntegrator):
    def __init__(self, props):
        super().__init__(props)
        self.radius = positive(props, "radius", defaults.AO_RADIUS, "dsgen_do")
        self.envmap = str(props.get("envmap", defaults.DO_ENVMAP))
        self.env = Environment.from_name(self.envmap)

    def kernel(self, scene):
        return do_radiance(scene, self.env, self.radius)

    def to_string(self):
        return f"DOIntegrator[radius={self.radius}, envmap={self.envmap}]"


mi.register_integrator("dsgen_do", lambda props: DOIntegrator(props))
