"""Per-pixel Monte Carlo estimates in dsgen's own camera model (pinhole or thin lens).

References are means over per-pixel samples of a radiance function. By default every sample's
ray goes through the pixel centre, as the attribute pass does, so that a reference differs from
the G-buffer only by its effect (lens blur, occlusion, ...), not by anti-aliasing; `subpixel`
"grid" spreads samples over a k x k grid inside the pixel for the aa effect.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.camera import Camera
from dsgen.render import jit

MAX_LANES = 1 << 22
"""Samples per kernel launch: bounds memory at large spp."""

Radiance = Callable[[mi.Ray3f, mi.Sampler], mi.Color3f]
"""(world rays, sampler) -> radiance along each ray, one lane per sample."""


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


def estimate(
    camera: Camera,
    radiance: Radiance,
    spp: int,
    seed: int,
    lens: ThinLens | None = None,
    subpixel: str = "centre",
) -> np.ndarray:
    """(H, W, 3) float32 mean of `spp` samples of `radiance` per pixel.

    Deterministic for a seed: samples are summed per pixel in a fixed order (block sums), never
    with atomics whose order would depend on threads.
    """
    if subpixel not in ("centre", "grid"):
        raise ValueError(f"unknown subpixel layout {subpixel!r}; known: centre, grid")
    if subpixel == "grid" and round(spp**0.5) ** 2 != spp:
        raise ValueError(f"a subpixel grid needs a square spp, got {spp}")
    pixels = camera.width * camera.height
    per_pass = spp if subpixel == "grid" else max(1, min(spp, MAX_LANES // pixels))
    total = np.zeros((pixels, 3), np.float64)
    sampler = mi.load_dict({"type": "independent"})
    done, call = 0, 0
    while done < spp:
        n = min(per_pass, spp - done)
        sampler.seed(seed + call, pixels * n)
        lane = dr.arange(mi.UInt32, pixels * n)
        rays = sample_rays(camera, lane // n, lane % n + done, spp, sampler, lens, subpixel)
        value = radiance(rays, sampler)
        dr.eval(value)  # one kernel for all three channels, not one per channel
        value = dr.block_sum(value, n)
        total += np.stack([np.array(value.x), np.array(value.y), np.array(value.z)], axis=1)
        done, call = done + n, call + 1
    return (total / spp).reshape(camera.height, camera.width, 3).astype(np.float32)
