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
from dsgen.render.materials import MaterialTable
from dsgen.render.shading import direct_light, facing
from dsgen.scene.model import PointLight


def _np(a, hw: tuple[int, int]) -> np.ndarray:
    """(H, W, C) float32 numpy array from a drjit array of width H*W."""
    x = np.array(a, dtype=np.float32)
    x = x.reshape(-1, 1) if x.ndim == 1 else x.T if x.shape[0] != hw[0] * hw[1] else x
    return x.reshape(hw[0], hw[1], -1)


def render_attributes(
    rs: RenderScene, camera: Camera, light: PointLight, table: MaterialTable
) -> dict[str, np.ndarray]:
    """Every attribute the attribute pass can fill, as (H, W, C) float32 arrays (schema names),
    and 'object': (H, W) int32 object index, -1 on background (for effects, never stored)."""
    ray = pixel_centre_rays(camera)
    si = rs.mi_scene.ray_intersect(ray, mi.RayFlags.All, True)  # coherent camera rays
    hit = si.is_valid()
    wo = -ray.d
    n = facing(si.sh_frame.n, wo)
    obj = rs.object_index(si)
    mat = table.lookup(obj, si.p, si.n, hit)
    L, Ldiff = direct_light(
        rs.mi_scene,
        si,
        n,
        wo,
        mat,
        jit.point(light.position),
        jit.color(light.intensity),
        hit,
    )
    zero3 = mi.Vector3f(0.0)
    p = dr.select(hit, si.p, zero3)
    out = {
        "p": p,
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
    dr.eval(obj, *out.values())
    hw = (camera.height, camera.width)
    arrays = {k: _np(v, hw) for k, v in out.items()}
    mask = arrays["mask"]
    R, origin = camera.rotation, camera.origin
    # Camera space as pure numpy: Ps = R^T (p - o), Ns = R^T Nw (exactly 0 on background).
    arrays["Ps"] = ((arrays.pop("p") - origin) @ R) * mask
    arrays["Ns"] = arrays["Nw"] @ R
    arrays["Ds"] = arrays["Ps"][..., 2:3].copy()
    arrays = {k: v.astype(np.float32) for k, v in arrays.items()}
    arrays["object"] = np.where(mask[..., 0] > 0, np.array(obj, np.int32).reshape(hw), -1)
    return arrays
