"""`dsgen_gi`: one diffuse indirect bounce within a world-space radius, before albedo.

Parameters
----------
radius : float, default 2.0
    Bounce rays longer than this (metres) bring no light.

Per sample: the camera ray's hit x, one cosine-distributed bounce ray, and the diffuse direct
light Ldiff (point light, hard shadow) leaving the point y it hits within `radius`; 0 where it
hits nothing. Its mean is the indirect irradiance at x over pi.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from dsgen import defaults
from dsgen.render import jit
from dsgen.render.integrators.base import ReferenceIntegrator, positive
from dsgen.render.materials import MaterialAt
from dsgen.render.mitsuba_scene import scene_light, scene_materials
from dsgen.render.shading import Radiance, first_hit, incident_light, phong, shading_normal


def gi_radiance(
    scene: mi.Scene,
    material_at: MaterialAt,
    position: mi.Point3f,
    intensity: mi.Color3f,
    radius: float,
) -> Radiance:
    """Radiance kernel for `estimate`: the one-bounce estimator above."""

    def sample(first, sampler):
        si, hit, n = first
        d = mi.Frame3f(n).to_world(mi.warp.square_to_cosine_hemisphere(sampler.next_2d()))
        bounce = si.spawn_ray(d)
        bounce.maxt = jit.scalar(radius)
        sy = scene.ray_intersect(bounce, hit)
        found = hit & sy.is_valid()
        ny = shading_normal(sy, -d)
        wi, scale, lit = incident_light(scene, sy, ny, position, intensity, found, False)
        _, fd = phong(material_at(sy, lit), ny, wi, -d)  # looked up where lit only
        return dr.select(lit, fd * scale, 0.0)

    return Radiance(first_hit, sample, miss=0.0)


class GIIntegrator(ReferenceIntegrator):
    def __init__(self, props):
        super().__init__(props)
        self.radius = positive(props, "radius", defaults.GI_RADIUS, "dsgen_gi")

    def kernel(self, scene):
        return gi_radiance(scene, scene_materials(scene), *scene_light(scene), self.radius)

    def to_string(self):
        return f"GIIntegrator[radius={self.radius}]"


mi.register_integrator("dsgen_gi", lambda props: GIIntegrator(props))
