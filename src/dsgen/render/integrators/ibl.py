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

from dsgen import defaults
from dsgen.render.environment import Environment
from dsgen.render.integrators.base import ReferenceIntegrator
from dsgen.render.materials import MaterialAt
from dsgen.render.mitsuba_scene import scene_materials
from dsgen.render.shading import Radiance, mis_weight, phong_eval_pdf, phong_sample


def ibl_radiance(scene: mi.Scene, material_at: MaterialAt, env: Environment) -> Radiance:
    """Radiance kernel for `estimate`: MIS estimate of the unshadowed Phong IBL. The material,
    normal and view direction are the pixel's (`at_hit`); a sample only draws and looks up."""

    def at_hit(ray, first):
        si, hit, n = first
        return hit, n, -ray.d, material_at(si, hit)

    def sample(point, sampler):
        hit, n, wo, mat = point

        def weighted(wi, le, pdf_own, pdf_other, f, ok):
            w = mis_weight(pdf_own, pdf_other)
            return dr.select(ok, le * f * dr.dot(n, wi) * w / pdf_own, 0.0)

        def above(wi, pdf_own):
            return hit & (dr.dot(n, wi) > 0) & (pdf_own > 0)

        # The map is read only for directions above the surface.
        wi_e, pdf_e, uv_e = env.sample(sampler.next_2d(hit), hit)
        f_e, pdf_be = phong_eval_pdf(mat, n, wo, wi_e)
        ok_e = above(wi_e, pdf_e)
        wi_b = phong_sample(mat, n, wo, sampler.next_2d(hit))
        f_b, pdf_b = phong_eval_pdf(mat, n, wo, wi_b)
        ok_b = above(wi_b, pdf_b)
        le_b, pdf_eb = env.eval_pdf(wi_b, ok_b)
        from_env = weighted(wi_e, env.lookup(uv_e, ok_e), pdf_e, pdf_be, f_e, ok_e)
        return from_env + weighted(wi_b, le_b, pdf_b, pdf_eb, f_b, ok_b)

    return Radiance(at_hit, sample, miss=0.0)


class IBLIntegrator(ReferenceIntegrator):
    def __init__(self, props):
        super().__init__(props)
        self.envmap = str(props.get("envmap", defaults.IBL_ENVMAP))
        self.env = Environment.from_name(self.envmap)

    def kernel(self, scene):
        return ibl_radiance(scene, scene_materials(scene), self.env)

    def to_string(self):
        return f"IBLIntegrator[envmap={self.envmap}]"


mi.register_integrator("dsgen_ibl", lambda props: IBLIntegrator(props))
