"""Horizon-based ambient occlusion (HBAO, Bavoil, Sainz and Dimitrov 2008): rays marched in
screen space from each pixel in a few directions; occlusion is the rise of the horizon's
elevation above the (biased) tangent's, attenuated with distance, averaged over directions.

Elevations are eye-space: the angle above the image plane, towards the camera. The tangent in a
marching direction is the surface's own line in the plane that the screen ray back-projects to,
so a flat neighbour rises exactly to it and an open plane gets no occlusion. The elevation
integral is the solid-angle share of the hemisphere, i.e. uniformly weighted, whatever the
reference's weighting (as in the paper's comparison). As in the paper (and HBAO+), the result
is then denoised by a depth-aware cross-bilateral blur (`blur`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dsgen.assess.baselines import common
from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.assess.baselines.gtao import ao_params, cross, dot, march, normalize


@dataclass(frozen=True)
class HBAOParams:
    directions: int = 8
    """Marching directions per pixel over a full turn, rotated per pixel by noise."""
    steps: int = 8
    """Depth-buffer samples along each direction, out to the projected effect radius."""
    angle_bias: float = 0.1
    """Radians added to the tangent elevation: hides false occlusion from coarse geometry
    and quantised depth at the cost of some true occlusion."""
    blur: int = 1
    """Radius in pixels of the depth-aware denoise run over the noisy estimate, as the shader
    ships it (HBAO's cross-bilateral blur); 0: the raw per-pixel-rotated estimate."""

    def __post_init__(self):
        if self.directions < 1 or self.steps < 1:
            raise ValueError(
                f"hbao: directions and steps must be >= 1, got {self.directions}, {self.steps}"
            )
        if not 0 <= self.angle_bias < math.pi / 2:
            raise ValueError(f"hbao: angle_bias must lie in [0, pi/2), got {self.angle_bias}")
        if self.blur < 0:
            raise ValueError(f"hbao: blur must be >= 0, got {self.blur}")


def elevation(v: torch.Tensor) -> torch.Tensor:
    """Eye-space elevation (B, H, W) of vectors v (B, 3, H, W): angle above the image plane,
    positive towards the camera (-z)."""
    return torch.atan2(-v[:, 2], torch.hypot(v[:, 0], v[:, 1]))


def tangent_elevation(Ps: torch.Tensor, N: torch.Tensor, D: torch.Tensor) -> torch.Tensor:
    """Eye-space elevation (B, H, W) of the surface's tangent towards D (B, 3, H, W): the line
    where the tangent plane at Ps meets the plane through the camera, Ps and D, which is what a
    screen-space march from Ps along D's projection walks on a flat surface."""
    S = cross(Ps, D)  # normal of that plane
    T = cross(S, N)
    T = T * torch.sign(dot(cross(Ps, T), S))[:, None]  # on D's side of Ps
    return elevation(T)


def shade(frame: Frame, p: HBAOParams) -> torch.Tensor:
    """(B, 1, H, W) AO in [0, 1], 1 on background."""
    radius, _ = ao_params(frame)
    Ps, mask = frame["Ps"], frame.mask  # (B, 1, H, W) bool
    b, h, w = frame.shape
    dev = frame.device
    N = normalize(frame["Ns"])
    fx = frame.K[:, 0, 0].view(b, 1, 1)
    fy = frame.K[:, 1, 1].view(b, 1, 1)
    rs = radius * fx / Ps[:, 2].clamp_min(1e-6)  # (B, H, W) effect radius in pixels
    xy = common.pixel_centres(h, w, dev)  # (1, 2, H, W)
    G = torch.cat([Ps, frame["mask"]], 1)
    angle_noise = common.interleaved_noise(h, w, dev)[:, 0]  # (1, H, W)
    step_noise = common.interleaved_noise(w, h, dev)[:, 0].transpose(-1, -2).contiguous()

    occlusion = torch.zeros(b, h, w, device=dev)
    for i in range(p.directions):
        theta = (i + angle_noise) * (2 * math.pi / p.directions)
        d = torch.stack([torch.cos(theta), torch.sin(theta)], 1)  # (1, 2, H, W)
        Dx, Dy = d[:, 0] / fx, d[:, 1] / fy
        tangent = tangent_elevation(Ps, N, torch.stack([Dx, Dy, torch.zeros_like(Dx)], 1))
        horizon = (tangent + p.angle_bias).clamp_max(math.pi / 2)
        sin_h = torch.sin(horizon)

        # --- march: each rise of the horizon adds its sine step, attenuated by W(r)
        for j in range(p.steps):
            offset = (rs * ((j + step_noise) / p.steps)).clamp_min(1.0)
            delta, r, valid = march(G, xy + offset[:, None] * d, Ps)
            # A sample snaps to a pixel centre, a little off the marching line: measure its
            # elevation over the tangent in its own direction, then add the line's tangent.
            e = elevation(delta) - tangent_elevation(Ps, N, delta) + tangent
            rise = valid & (r < radius) & (e > horizon)
            sin_e = torch.sin(e)
            attenuation = 1 - (r / radius) ** 2
            occlusion += torch.where(rise, attenuation * (sin_e - sin_h), 0.0)
            horizon = torch.where(rise, e, horizon)
            sin_h = torch.where(rise, sin_e, sin_h)
    ao = (1 - occlusion / p.directions).clamp(0, 1)
    ao = common.depth_aware_blur(ao[:, None], Ps, N, mask, p.blur)
    return torch.where(mask, ao, torch.ones_like(ao))


SPEC = BaselineSpec(
    name="hbao",
    effect="ao",
    citation="Bavoil, Sainz, Dimitrov 2008, Image-space horizon-based ambient occlusion",
    description="screen-space ray marching, horizon minus tangent elevation, 1 - r^2/R^2 falloff",
    params=HBAOParams,
    shade=shade,
    reads=("Ns", "Ps", "mask"),
    presets={"paper": {"directions": 16, "steps": 24}, "raw": {"blur": 0}},
    ladder=(  # the cheapest rungs trade the blur for time, so a CPU network's time can be met
        {"directions": 2, "steps": 2, "blur": 0},
        {"directions": 2, "steps": 2},
        {"directions": 2, "steps": 4},
        {"directions": 4, "steps": 4},
        {"directions": 4, "steps": 8},
        {"directions": 8, "steps": 8},
        {"directions": 8, "steps": 16},
        {"directions": 12, "steps": 16},
        {"directions": 16, "steps": 16},
        {"directions": 16, "steps": 24},
        {"directions": 16, "steps": 32},
    ),
)
