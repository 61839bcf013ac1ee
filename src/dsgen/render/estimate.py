"""Per-pixel Monte Carlo estimates: references are means over per-pixel samples of a radiance
kernel, each sample given its camera ray and that ray's first hit.

Where every sample of a pixel starts with the same ray (through the pixel centre, as the
attribute pass traces it: ao, gi, do, ibl, mb's instants), the first hit and all a sample needs
from it (the kernel's `at_hit`: its shading normal, material, direct light) are evaluated once
per pixel, so only the rays that carry the estimate's information are traced per sample.
Through a lens (dof) or at sampled points inside the pixel (aa) every sample has its own ray and
runs both stages.

Each lane loops over a share of its pixel's samples inside one kernel (a symbolic loop) and
sums them in order: nothing per sample is written to memory, so memory does not grow with spp,
and a lane reads its pixel's state once, not once per sample. Against launches of one lane per
sample (4 M a launch) this measured ibl 25 % faster, ao 7 %, gi 3 %, do the same.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.camera import Camera
from dsgen.render.film import ThinLens, pixel_centre_rays, sample_rays
from dsgen.render.sampler import Sobol, pixel_seed
from dsgen.render.shading import Radiance, primary_hit
from dsgen.seeds import SAMPLERS, check_sampler, replicate_seed

LANES = 1 << 20
"""Lanes per launch, about: each pixel's samples are split over LANES / pixels lanes (at most
spp), so that small images keep every thread busy and large ones balance sky against geometry.
Chosen by measurement (courtyard, 256 x 256: 2^20 beat 2^16, 2^18 and 2^22 on ao, do, gi)."""


def estimate(
    camera: Camera,
    scene: mi.Scene,
    radiance: Radiance,
    spp: int,
    seed: int,
    lens: ThinLens | None = None,
    jitter: bool = False,
    sampler: str = SAMPLERS[0],
) -> np.ndarray:
    """(H, W, 3) float32 mean of `spp` samples of `radiance` per pixel, drawn by `sampler`
    (`render/sampler.py`: 'sobol', or Mitsuba's 'independent' white noise); through the pixel
    centres, a lens, or with `jitter` through sampled points of each pixel (aa).

    Deterministic for a seed: a sobol point is a function of (seed, pixel, sample index, draw)
    and an independent lane draws from its own stream; every lane sums its samples in order,
    and a pixel's lanes are summed in a fixed order (block sums), never with atomics whose
    order would depend on threads.
    """
    check_sampler(sampler)
    pixels = camera.width * camera.height
    split = max(1, min(spp, -(-LANES // pixels)))
    lane = dr.arange(mi.UInt32, pixels * split)
    pixel, part = lane // split, lane % split
    shared = lens is None and not jitter
    sampled = mi.Bool(True)  # lanes that draw samples
    if shared:
        ray = pixel_centre_rays(camera)
        first = primary_hit(scene, ray)
        state = radiance.at_hit(ray, first)
        if radiance.miss is not None:
            sampled = first[1]
        dr.eval(state, sampled)
        if split > 1:
            state = dr.gather(type(state), state, pixel)
            sampled = dr.gather(mi.Bool, sampled, pixel) if radiance.miss is not None else sampled
    if sampler == "independent":  # a stateful stream per lane, carried by the loop
        white = mi.load_dict({"type": "independent"})
        white.seed(seed, pixels * split)
        streams: tuple = (white,)
    else:
        seeds, streams = pixel_seed(seed, pixel), ()

    def body(total, i, *streams):
        k = i * split + part
        draws = streams[0] if streams else Sobol(seeds, k)
        if shared:
            value = radiance.sample(state, draws)
        else:
            rays = sample_rays(camera, pixel, draws, lens, jitter)
            value = radiance(rays, primary_hit(scene, rays), draws)
        return total + value, i + 1, *streams

    total, *_ = dr.while_loop(
        state=(dr.zeros(mi.Color3f, pixels * split), mi.UInt32(0), *streams),
        cond=lambda total, i, *streams: sampled & (i * split + part < spp),
        body=body,
    )
    if shared and radiance.miss is not None:  # each lane's share of spp, all of value `miss`
        share = mi.Float((spp - part + split - 1) // split)
        total = dr.select(sampled, total, mi.Color3f(radiance.miss) * share)
    dr.eval(total)  # one kernel for all three channels, not one per channel
    total = dr.block_sum(total, split)
    image = np.stack([np.array(total.x), np.array(total.y), np.array(total.z)], axis=1)
    return (image / spp).reshape(camera.height, camera.width, 3).astype(np.float32)


def estimate_noise(
    camera: Camera,
    scene: mi.Scene,
    radiance: Radiance,
    spp: int,
    seed: int,
    replicates: int,
    lens: ThinLens | None = None,
    jitter: bool = False,
    sampler: str = SAMPLERS[0],
) -> tuple[np.ndarray, np.ndarray]:
    """((H, W, 3) mean, (H, W, 3) standard error) of `replicates` independently seeded
    estimates of spp / replicates samples each (spp a multiple of replicates): the spread of
    independent replicates estimates the mean's error without bias, for white noise and
    scrambled nets alike."""
    if replicates < 2 or spp % replicates:
        raise ValueError(f"--noise needs spp a multiple of {replicates}, got {spp}")
    share = spp // replicates
    images = np.stack(
        [
            estimate(camera, scene, radiance, share, replicate_seed(seed, r), lens, jitter, sampler)
            for r in range(replicates)
        ]
    )
    error = images.std(0, ddof=1) / np.sqrt(replicates)
    return images.mean(0).astype(np.float32), error.astype(np.float32)
