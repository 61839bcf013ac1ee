"""Camera rays in dsgen's own camera model (pinhole or thin lens): through pixel centres, as the
attribute pass traces them, through sampled points inside each pixel (aa), or through a lens
(dof)."""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi

from dsgen.camera import Camera
from dsgen.render import jit
from dsgen.render.sampler import Draws


@dataclass(frozen=True)
class ThinLens:
    """An ideal thin lens: a disk of `aperture_radius` (m) at the camera, focused at the plane
    z = `focus_distance` (m) in camera space, as Mitsuba's `thinlens` sensor models it."""

    aperture_radius: float
    focus_distance: float


def _draw(sampler: Draws | None) -> mi.Point2f:
    """The sampler's next 2D draw; jittered and lens rays need a sampler."""
    if sampler is None:
        raise ValueError("jittered rays and rays through a lens need a sampler")
    return sampler.next_2d()


def sample_rays(
    camera: Camera,
    pixel: mi.UInt32,
    sampler: Draws | None,
    lens: ThinLens | None,
    jitter: bool,
) -> mi.Ray3f:
    """World rays of one sample in each pixel `pixel` (row-major index): through the pixel
    centre, or with `jitter` through a point of the pixel that the sampler draws (aa); through
    a lens, from a point of its disk that the sampler draws next (dof)."""
    K = camera.K
    fx, fy, cx, cy = (jit.scalar(v) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    u, v = mi.Float(pixel % camera.width), mi.Float(pixel // camera.width)
    offset = _draw(sampler) if jitter else mi.Point2f(0.5)
    u, v = u + offset.x, v + offset.y
    d = mi.Vector3f((u - cx) / fx, (v - cy) / fy, 1.0)
    o = mi.Point3f(0.0)
    if lens is not None:
        # Aim at the point of the pinhole ray on the focal plane, from a point on the lens disk.
        focus = d * jit.scalar(lens.focus_distance)
        disk = mi.warp.square_to_uniform_disk_concentric(_draw(sampler))
        o = mi.Point3f(disk.x, disk.y, 0.0) * jit.scalar(lens.aperture_radius)
        d = focus - o
    R = jit.matrix3(camera.rotation)
    return mi.Ray3f(jit.point(camera.origin) + R @ o, dr.normalize(R @ d))


def pixel_centre_rays(camera: Camera) -> mi.Ray3f:
    """World rays through every pixel centre, row-major (H * W lanes): the G-buffer's rays."""
    pixel = dr.arange(mi.UInt32, camera.width * camera.height)
    return sample_rays(camera, pixel, None, None, False)
