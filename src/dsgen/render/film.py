"""Camera rays in dsgen's own camera model (pinhole or thin lens): through pixel centres, as the
attribute pass traces them, on a k x k grid inside each pixel (aa), or through a lens (dof)."""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi

from dsgen.camera import Camera
from dsgen.render import jit


@dataclass(frozen=True)
class ThinLens:
    """An ideal thin lens: a disk of `aperture_radius` (m) at the camera, focused at the plane
    z = `focus_distance` (m) in camera space, as Mitsuba's `thinlens` sensor models it."""

    aperture_radius: float
    focus_distance: float


def sample_rays(
    camera: Camera,
    pixel: mi.UInt32,
    sample: mi.UInt32,
    spp: int,
    sampler: mi.Sampler | None,
    lens: ThinLens | None,
    subpixel: str,
) -> mi.Ray3f:
    """World rays of sample `sample` (of `spp`) in pixel `pixel` (row-major index)."""
    K = camera.K
    fx, fy, cx, cy = (jit.scalar(v) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    u, v = mi.Float(pixel % camera.width), mi.Float(pixel // camera.width)
    if subpixel == "grid":
        k = int(round(spp**0.5))
        u += (mi.Float(sample % k) + 0.5) / k
        v += (mi.Float(sample // k) + 0.5) / k
    else:
        u, v = u + 0.5, v + 0.5
    d = mi.Vector3f((u - cx) / fx, (v - cy) / fy, 1.0)
    o = mi.Point3f(0.0)
    if lens is not None:
        # Aim at the point of the pinhole ray on the focal plane, from a point on the lens disk.
        focus = d * jit.scalar(lens.focus_distance)
        disk = mi.warp.square_to_uniform_disk_concentric(sampler.next_2d())
        o = mi.Point3f(disk.x, disk.y, 0.0) * jit.scalar(lens.aperture_radius)
        d = focus - o
    R = jit.matrix3(camera.rotation)
    return mi.Ray3f(jit.point(camera.origin) + R @ o, dr.normalize(R @ d))


def pixel_centre_rays(camera: Camera) -> mi.Ray3f:
    """World rays through every pixel centre, row-major (H * W lanes): the G-buffer's rays."""
    pixel = dr.arange(mi.UInt32, camera.width * camera.height)
    return sample_rays(camera, pixel, mi.UInt32(0), 1, None, None, "centre")
