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


def to_numpy(out: dict, hw: tuple[int, int]) -> dict[str, np.ndarray]:
    """Each drjit array of `out` (width H*W) as an (H, W, C) float32 numpy view into one block
    of channel planes, evaluated in one kernel and each component copied once as it lies.
    Converting array by array interleaved each in a kernel of its own and copied it twice
    (17 ms of 45 at 512 x 512)."""
    parts = {name: list(v) if dr.size_v(v) == 3 else [v] for name, v in out.items()}
    dr.eval(*out.values())
    planes = np.empty((sum(len(c) for c in parts.values()), *hw), np.float32)
    views, k = {}, 0
    for name, components in parts.items():
        for i, c in enumerate(components):
            planes[k + i].reshape(-1)[:] = c.numpy()  # a constant (width 1) broadcasts
        views[name] = planes[k : k + len(components)].transpose(1, 2, 0)
        k += len(components)
    return views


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


def camera_space(out: dict, camera: Camera) -> dict:
    """The G-buffer as stored: Ps, Ns and Ds added in the camera's (OpenCV) space on the
    device, Ps = R^T (p - o) and Ns = R^T Nw (both exactly 0 on background), 'p' dropped."""
    out = dict(out)
    R = jit.matrix3(camera.rotation.T)
    hit = out["mask"] > 0
    out["Ps"] = dr.select(hit, R @ (out.pop("p") - jit.point(camera.origin)), 0.0)
    out["Ns"] = R @ out["Nw"]
    out["Ds"] = out["Ps"].z
    return out


def render_attributes(
    rs: RenderScene, camera: Camera, light: PointLight, table: MaterialTable
) -> dict[str, np.ndarray]:
    """Every attribute the attribute pass can fill, as (H, W, C) float32 arrays (schema names),
    and 'object': (H, W) int32 object index, -1 on background (for effects, never stored)."""
    position, intensity = jit.point(light.position), jit.color(light.intensity)
    ray = pixel_centre_rays(camera)
    si, out = gbuffer(rs.mi_scene, ray, view_materials(rs, table), position, intensity)
    out = camera_space(out, camera)
    obj = rs.object_index(si)
    dr.schedule(obj)  # in the same kernel as the buffers
    hw = (camera.height, camera.width)
    arrays = to_numpy(out, hw)
    mask = arrays["mask"]
    arrays["object"] = np.where(mask[..., 0] > 0, np.array(obj, np.int32).reshape(hw), -1)
    return arrays
