"""`dsgen_direct`: direct light L (Phong, the scene's point light, hard shadows) at the first hit;
with Mitsuba's `thinlens` sensor it is the dof reference, `dsgen render --effect dof`'s kernel."""

from __future__ import annotations

import mitsuba as mi

from dsgen.render.integrators.base import ReferenceIntegrator
from dsgen.render.mitsuba_scene import scene_light, scene_materials
from dsgen.render.shading import direct_radiance


class DirectIntegrator(ReferenceIntegrator):
    def kernel(self, scene):
        return direct_radiance(scene, scene_materials(scene), *scene_light(scene))

    def to_string(self):
        return "DirectIntegrator[]"


mi.register_integrator("dsgen_direct", lambda props: DirectIntegrator(props))
