"""The attribute pass: one ray per pixel centre, like a rasterizer's G-buffer, all attributes.

No jitter and no filtering across pixels; normals are flipped to face the camera.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.camera import Camera
from dsgen.render import jit
from dsgen.render.film import pixel_centre_rays
from dsgen.render.geometry import RenderScene
from dsgen.render.materials import MaterialAt, MaterialTable, view_materials
from dsgen.render.shading import direct_light, shading_normal
from dsgen.scene.model import PointLight


def to_numpy(a, hw: tuple[int, int]) -> np.ndarray:
    """(H, W, C) float32 numpy array from a drjit array of width H*W."""
    x = np.array(a, dtype=np.float32)
    x = x.reshape(-1, 1) if x.ndim == 1 else x.T if x.shape[0] != hw[0] * hw[1] else x
    return x.reshape(hw[0], hw[1], -1)


def gbuffer(
    scene: mi.Scene,
    ray: mi.Ray3f,
    material_at: MaterialAt,
    position: mi.Point3f,
    intensity: mi.Color3f,
) -> tuple[mi.SurfaceInteraction3f, dict]:
    """The world-space G-buffer of camera rays `ray` (one per pixel): the hits and, per buffer
    name, a drjit array ('p' the position; Nw, Cw, Rdiff, Rspec, Rgloss, Rscatt, L, Ldiff, mask),
    0 where a ray misses. The one attribute kernel, for dsgen's views and `dsgen_gbuffer`."""
    si = scene.ray_intersect(ray, mi.RayFlags.All, True)  # coherent camera rays
    hit = si.is_valid()
    wo = -ray.d
    n = shading_normal(si, wo)
    mat = material_at(si, hit)
    L, Ldiff = direct_light(scene, si, n, wo, mat, position, intensity, hit)
    zero3 = mi.Vector3f(0.0)
    return si, {
        "p": dr.select(hit, si.p, zero3),
        "Nw": dr.select(hit, n, zero3),
        "Cw": dr.select(hit, wo, zero3),
        "Rdiff": dr.select(hit, mat.rdiff, 0.0),
        "Rspec": dr.select(hit, mat.rspec, 0.0),
        "Rgloss": dr.select(hit, mat.rgloss, 0.0),
        "Rscatt": dr.select(hit, mat.rscatt, 0.0),
        "L": L,
        "Ldiff": Ldiff,
        "mask": dr.select(hit, 1.0, 0.0),
    }


def camera_space(arrays: dict[str, np.ndarray], camera: Camera) -> dict[str, np.ndarray]:
    """The G-buffer as stored: Ps, Ns and Ds added in the camera's (OpenCV) space, as pure
    numpy, Ps = R^T (p - o), Ns = R^T Nw (exactly 0 on background); float32."""
    arrays = dict(arrays)
    mask = arrays["mask"]
    R, origin = camera.rotation, camera.origin
    arrays["Ps"] = ((arrays.pop("p") - origin) @ R) * mask
    arrays["Ns"] = arrays["Nw"] @ R
    arrays["Ds"] = arrays["Ps"][..., 2:3].copy()
    return {k: v.astype(np.float32, copy=False) for k, v in arrays.items()}


def render_attributes(
    rs: RenderScene, camera: Camera, light: PointLight, table: MaterialTable
) -> dict[str, np.ndarray]:
    """Every attribute the attribute pass can fill, as (H, W, C) float32 arrays (schema names),
    and 'object': (H, W) int32 object index, -1 on background (for effects, never stored)."""
    position, intensity = jit.point(light.position), jit.color(light.intensity)
    ray = pixel_centre_rays(camera)
    si, out = gbuffer(rs.mi_scene, ray, view_materials(rs, table), position, intensity)
    obj = rs.object_index(si)
    dr.eval(obj, *out.values())
    hw = (camera.height, camera.width)
    arrays = camera_space({k: to_numpy(v, hw) for k, v in out.items()}, camera)
    mask = arrays["mask"]
    arrays["object"] = np.where(mask[..., 0] > 0, np.array(obj, np.int32).reshape(hw), -1)
    return arrays
