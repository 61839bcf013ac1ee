"""`dsgen_gbuffer`: the paper's deferred-shading buffers of any Mitsuba scene, as `dsgen render`
writes them: one ray through each pixel centre (no jitter, no filter), camera space OpenCV.

Parameters
----------
buffers : string, default "all"
    Comma-separated schema names (Ps, Ns, Nw, Ds, Cw, Rdiff, Rspec, Rgloss, Rscatt, L, Ldiff,
    mask), or "all".

`mi.render(scene, integrator=...)` returns an (H, W, C) tensor whose channels are
`aov_names()`, the schema's EXR channel names (Ps.X, Ps.Y, ..., mask) in the order asked for.
Materials are the scene's BSDFs (`dsgen_phong`'s own Phong parameters; any other BSDF's diffuse
reflectance as Rdiff), L and Ldiff are lit by its point emitter, and the camera is its
`perspective` sensor: the same kernel (`attributes.gbuffer`) as dsgen's attribute pass.
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np

from dsgen.render.attributes import camera_space, gbuffer, to_numpy
from dsgen.render.film import pixel_centre_rays
from dsgen.render.mitsuba_scene import scene_camera, scene_light, scene_materials
from dsgen.schema import ATTRIBUTES

FILLED = [b.name for b in ATTRIBUTES.values() if b.filled_by == "attributes"]
"""The buffers the attribute pass fills (the effects' own, such as F, need their effect)."""


def parse_buffers(text: str) -> list[str]:
    names = FILLED if text == "all" else [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in FILLED]
    if unknown or not names:
        raise ValueError(
            f"dsgen_gbuffer: buffers {text!r}: expected 'all' or names among {', '.join(FILLED)}"
        )
    return names


class GBufferIntegrator(mi.SamplingIntegrator):
    def __init__(self, props: mi.Properties):
        super().__init__(props)
        self.buffers = parse_buffers(str(props.get("buffers", "all")))

    def aov_names(self):
        return [c for n in self.buffers for c in ATTRIBUTES[n].exr_channels]

    def check(self, scene: mi.Scene, sensor) -> None:
        """Refuse, with the plugin's ValueError, a scene or sensor `render` could not read."""
        scene_camera(scene.sensors()[sensor] if isinstance(sensor, int) else sensor)
        if {"L", "Ldiff"} & set(self.buffers):
            scene_light(scene)
        scene_materials(scene)

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        if isinstance(sensor, int):
            sensor = scene.sensors()[sensor]
        camera = scene_camera(sensor)
        if {"L", "Ldiff"} & set(self.buffers):
            position, intensity = scene_light(scene)
        else:  # no light needed: none required
            position, intensity = mi.Point3f(0.0), mi.Color3f(0.0)
        ray = pixel_centre_rays(camera)
        _, out = gbuffer(scene, ray, scene_materials(scene), position, intensity)
        arrays = to_numpy(camera_space(out, camera), (camera.height, camera.width))
        return mi.TensorXf(np.concatenate([arrays[n] for n in self.buffers], -1))

    def sample(self, scene, sampler, ray, medium=None, active=True):
        raise RuntimeError("dsgen_gbuffer renders whole images: use mi.render(scene, integrator)")

    def to_string(self):
        return f"GBufferIntegrator[buffers={','.join(self.buffers)}]"


mi.register_integrator("dsgen_gbuffer", lambda props: GBufferIntegrator(props))
