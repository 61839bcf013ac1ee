"""`dsgen_ibl`: one fixed environment map reflected through the Phong BRDF of the visible point,
unshadowed (incoming light is taken as unblocked, as in the paper).

Parameters
----------
envmap : string, default "studio"
    A built-in map name (sky, studio) or an equirectangular .exr / .hdr: the map the reference
    bakes (the scene's own emitters are not read).

Each sample draws one direction from the environment map and one from the Phong lobes and
combines them with the power heuristic (multiple importance sampling), so that both sharp
lights in the map and glossy lobes converge.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from dsgen.render.environment import Environment
from dsgen.render.integrators.base import ReferenceIntegrator
from dsgen.render.materials import MaterialAt
from dsgen.render.mitsuba_scene import scene_materials
from dsgen.render.shading import mis_weight, phong, phong_pdf, phong_sample


def ibl_radiance(scene: mi.Scene, material_at: MaterialAt, env: Environment):
    """Radiance kernel for `estimate`: MIS estimate of the unshadowed Phong IBL."""

    def radiance(ray, first, sampler):
        si, hit, n = first
        wo = -ray.d
        mat = material_at(si, hit)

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


class IBLIntegrator(ReferenceIntegrator):
    def __init__(self, props):
        super().__init__(props)
        self.envmap = str(props.get("envmap", "studio"))
        self.env = Environment.from_name(self.envmap)

    def kernel(self, scene):
        return ibl_radiance(scene, scene_materials(scene), self.env)

    def to_string(self):
        return f"IBLIntegrator[envmap={self.envmap}]"


mi.register_integrator("dsgen_ibl", lambda props: IBLIntegrator(props))
