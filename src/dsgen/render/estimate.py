"""Per-pixel Monte Carlo estimates: references are means over per-pixel samples of a radiance
kernel, each sample given its camera ray and that ray's first hit.

Where every sample of a pixel starts with the same ray (through the pixel centre, as the
attribute pass traces it: ao, gi, do, ibl, mb's instants), the first hit is traced once per
pixel and handed to each of its samples, so only the rays that carry the estimate's information
are traced per sample. Through a lens (dof) or on a sub-pixel grid (aa) every sample has its own
ray and traces its own hit. The samplers' streams are the same either way.
"""

from __future__ import annotations

from collections.abc import Callable

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.camera import Camera
from dsgen.render.film import ThinLens, pixel_centre_rays, sample_rays
from dsgen.render.shading import PrimaryHit, primary_hit, shading_normal

MAX_LANES = 1 << 22
"""Samples per kernel launch: bounds memory at large spp."""

Radiance = Callable[[mi.Ray3f, PrimaryHit, mi.Sampler], mi.Color3f]
"""(camera rays, their first hits, sampler) -> radiance along each ray, one lane per sample."""


class PixelHits:
    """The first hit of every pixel-centre ray, evaluated once, handed out to sample lanes."""

    def __init__(self, scene: mi.Scene, camera: Camera):
        self.ray = pixel_centre_rays(camera)
        si = scene.ray_intersect(self.ray, mi.RayFlags.All, True)  # coherent camera rays
        self.fields = (si.p, si.n, si.sh_frame.n, si.uv, si.t, si.shape)
        dr.eval(self.ray, *self.fields)

    def lanes(self, pixel: mi.UInt32) -> tuple[mi.Ray3f, PrimaryHit]:
        """Rays and first hits of lanes whose pixel is `pixel`: gathers, no tracing."""
        o = dr.gather(mi.Point3f, self.ray.o, pixel)
        d = dr.gather(mi.Vector3f, self.ray.d, pixel)
        ray = mi.Ray3f(o, d)
        p, n, ns, uv, t, shape = self.fields
        si = dr.zeros(mi.SurfaceInteraction3f, dr.width(pixel))
        si.p = dr.gather(mi.Point3f, p, pixel)
        si.n = dr.gather(mi.Normal3f, n, pixel)
        si.sh_frame = mi.Frame3f(dr.gather(mi.Normal3f, ns, pixel))
        si.uv = dr.gather(mi.Point2f, uv, pixel)
        si.t = dr.gather(mi.Float, t, pixel)
        si.shape = dr.gather(mi.ShapePtr, shape, pixel)
        si.time = ray.time
        si.wavelengths = ray.wavelengths
        si.wi = si.sh_frame.to_local(-d)
        return ray, (si, si.is_valid(), shading_normal(si, -d))


def estimate(
    camera: Camera,
    scene: mi.Scene,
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
    shared = PixelHits(scene, camera) if lens is None and subpixel == "centre" else None
    per_pass = spp if subpixel == "grid" else max(1, min(spp, MAX_LANES // pixels))
    total = np.zeros((pixels, 3), np.float64)
    sampler = mi.load_dict({"type": "independent"})
    done, call = 0, 0
    while done < spp:
        n = min(per_pass, spp - done)
        sampler.seed(seed + call, pixels * n)
        lane = dr.arange(mi.UInt32, pixels * n)
        if shared is not None:
            rays, first = shared.lanes(lane // n)
        else:
            rays = sample_rays(camera, lane // n, lane % n + done, spp, sampler, lens, subpixel)
            first = primary_hit(scene, rays)
        value = radiance(rays, first, sampler)
        dr.eval(value)  # one kernel for all three channels, not one per channel
        value = dr.block_sum(value, n)
        total += np.stack([np.array(value.x), np.array(value.y), np.array(value.z)], axis=1)
        done, call = done + n, call + 1
    return (total / spp).reshape(camera.height, camera.width, 3).astype(np.float32)
