"""What a Mitsuba scene (any XML or dict scene) holds, in dsgen's terms: the material at each hit,
the point light, the camera of a sensor. The reference integrators and `dsgen_gbuffer` read a
scene through these, and dsgen's own views through `materials.view_materials`, so that both run
the same kernels."""

from __future__ import annotations

from typing import Any

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.camera import OPENCV_TO_MITSUBA, Camera
from dsgen.render.bsdf import PhongBSDF
from dsgen.render.materials import MaterialAt, SurfaceMaterial

NEUTRAL: dict[str, Any] = {"rspec": (0.0, 0.0, 0.0), "rgloss": 1.0, "rscatt": (0.01, 0.01, 0.01)}
"""Rspec, Rgloss and Rscatt of a BSDF that is not `dsgen_phong` (its Rdiff is its own diffuse
reflectance): no specular lobe, the recipes' default mean free path."""


PLUGIN = {
    "SmoothConductor": "conductor",
    "RoughConductor": "roughconductor",
    "SmoothDielectric": "dielectric",
    "RoughDielectric": "roughdielectric",
    "ThinDielectric": "thindielectric",
    "Hair": "hair",
    "Measured": "measured",
    "MeasuredPolarized": "measured_polarized",
    "Polarizer": "polarizer",
    "Retarder": "retarder",
    "TwoSidedBRDF": "twosided",
    "BumpMap": "bumpmap",
    "NormalMap": "normalmap",
    "Null": "null",
}
"""Plugin names of the Mitsuba BSDF classes a scene may hold with no diffuse lobe, for errors."""


def scene_materials(scene: mi.Scene) -> MaterialAt:
    """The MaterialAt of a Mitsuba scene: Rdiff is each BSDF's diffuse reflectance at the hit
    (textures included); Rspec, Rgloss and Rscatt are a `dsgen_phong`'s own, else NEUTRAL.
    A BSDF with no diffuse lobe (a metal, glass, either inside twosided or bumpmap) is refused,
    naming its shape: read as dsgen's materials it would shade black."""
    shapes = scene.shapes()
    rows = []
    for shape in shapes:
        bsdf = shape.bsdf()
        if not mi.has_flag(bsdf.flags(), mi.BSDFFlags.Diffuse):
            kind = PLUGIN.get(bsdf.class_name(), bsdf.class_name())
            raise ValueError(
                f"shape '{shape.id()}' has a '{kind}' BSDF with no diffuse lobe, which dsgen "
                "cannot map "
                "(its shading reads a diffuse reflectance and a Phong lobe: it would render "
                "black); expected diffuse, plastic, roughplastic, principled or dsgen_phong"
            )
        if isinstance(bsdf, PhongBSDF):
            rows.append((tuple(bsdf.rspec), bsdf.rgloss, tuple(bsdf.rscatt)))
        else:
            rows.append((NEUTRAL["rspec"], NEUTRAL["rgloss"], NEUTRAL["rscatt"]))
    ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]) for s in shapes]
    index = np.zeros(max(ids) + 1, np.uint32)
    index[ids] = np.arange(len(ids), dtype=np.uint32)
    index = mi.UInt32(index)
    rspec = mi.Color3f(np.array([r[0] for r in rows], np.float32).T)
    rgloss = mi.Float(np.array([r[1] for r in rows], np.float32))
    rscatt = mi.Color3f(np.array([r[2] for r in rows], np.float32).T)

    def at(si: mi.SurfaceInteraction3f, active: mi.Bool) -> SurfaceMaterial:
        k = dr.gather(mi.UInt32, index, dr.reinterpret_array(mi.UInt32, si.shape), active)
        return SurfaceMaterial(
            mi.Color3f(si.bsdf().eval_diffuse_reflectance(si, active)),
            dr.gather(mi.Color3f, rspec, k, active),
            dr.gather(mi.Float, rgloss, k, active),
            dr.gather(mi.Color3f, rscatt, k, active),
        )

    return at


def scene_light(scene: mi.Scene) -> tuple[mi.Point3f, mi.Color3f]:
    """Position and intensity of the scene's point emitter (dsgen's light model is one point
    light); one clear error without one."""
    for emitter in scene.emitters():
        params = mi.traverse(emitter)
        if "position" in params.keys() and "intensity.value" in params.keys():
            return mi.Point3f(params["position"]), mi.Color3f(params["intensity.value"])
    raise ValueError("the scene has no point emitter; dsgen's direct light L needs one")


def scene_camera(sensor: mi.Sensor) -> Camera:
    """The dsgen pinhole camera (OpenCV camera space) that shows what a `perspective` sensor
    shows, refused for sensors it cannot be (other types, shifted principal points, crops)."""
    params = mi.traverse(sensor)
    keys = params.keys()
    if "x_fov" not in keys:
        raise ValueError(f"expected a 'perspective' sensor, got {type(sensor).__name__}")
    shift = (
        float(dr.slice(params["principal_point_offset_x"])),
        float(dr.slice(params["principal_point_offset_y"])),
    )
    film = sensor.film()
    if shift != (0.0, 0.0) or list(film.crop_size()) != list(film.size()):
        raise ValueError("a sensor with a shifted principal point or a film crop is not supported")
    width, height = (int(v) for v in film.size())
    to_world = np.array(params["to_world"].matrix, np.float64).reshape(4, 4) @ OPENCV_TO_MITSUBA
    return Camera(to_world, float(dr.slice(params["x_fov"])), width, height)
