"""Screen-space directional occlusion (Ritschel, Grosch and Seidel 2009, the direct-light part):
cosine-distributed directions around the normal, one sample point per direction at a random
distance within the radius; a point hidden behind the depth buffer by a surface within the
radius blocks its direction, the others bring the environment's radiance from that direction.

The reference is (1/pi) * integral of V(w) Le(w) cos dw; with cosine-distributed directions its
estimate is the plain mean of V * Le. Le is read from the map prefiltered by a Phong lobe of the
solid angle one sample stands for (2 pi / samples, i.e. exponent samples - 1), so that a small
sun spreads over the directions that sample it instead of being missed or hit at full power.
The depth test uses the hiding pixel's tangent plane (Ps, Ns) where the sample's own camera ray
crosses it, so a flat receiver never hides its own samples. The per-pixel-rotated estimate is
then denoised by a geometry-aware blur (`blur`), as RGS09 filter their interleaved samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dsgen.assess.baselines import common
from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.assess.baselines.environment import load, lookup
from dsgen.effects.do import DOParams


@dataclass(frozen=True)
class SSDOParams:
    samples: int = 32
    """Directions per pixel (the paper's same-time setting: 10 x 10 = 100)."""
    steps: int = 1
    """Sample points per direction, stratified along it (RGS09: 1); more converge to a ray march
    and to the ray-traced visibility where the depth buffer shows the occluders."""
    prefilter: bool = True
    """Read Le from the map blurred to one sample's solid angle; off: the full-resolution map."""
    resolution: int = 128
    """Most rows of the prefiltered map."""
    blur: int = 2
    """Radius in pixels of the geometry-aware denoise over the per-pixel-rotated estimate, as
    RGS09 filter their interleaved samples; 0: the raw estimate."""

    def __post_init__(self):
        if self.samples < 1 or self.steps < 1:
            raise ValueError(f"samples and steps must be >= 1, got {self.samples}, {self.steps}")
        if self.blur < 0:
            raise ValueError(f"ssdo: blur must be >= 0, got {self.blur}")


def tangent_frame(n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two unit tangents (B, 3, ...) completing unit normals n (B, 3, ...) to an orthonormal
    frame, without branches (Duff et al. 2017)."""
    x, y, z = n.unbind(1)
    sign = torch.where(z >= 0, 1.0, -1.0)
    a = -1 / (sign + z)
    b = x * y * a
    t = torch.stack([1 + sign * x * x * a, sign * b, -sign * x], 1)
    s = torch.stack([b, sign + y * y * a, -y], 1)
    return t, s


def screen(frame: Frame, *extra: str) -> torch.Tensor:
    """(B, 7 + ..., H, W) the buffers a depth-tested sample reads, stacked for one fetch per
    sample: Ps, Ns, mask, then `extra` buffers."""
    return torch.cat([frame["Ps"], frame["Ns"], frame["mask"]] + [frame[n] for n in extra], 1)


def hidden(
    stack: torch.Tensor, K: torch.Tensor, P: torch.Tensor, X: torch.Tensor, radius: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Whether camera-space point X (B, 3, H, W) lies behind the surface seen at its pixel, that
    surface being within `radius` of the receiver P along the ray from P through X: ((B, H, W)
    bool, the `screen` stack at X's pixel (B, C, H, W), the distance along that ray to the seen
    surface's tangent plane (B, H, W))."""
    h, w = stack.shape[-2:]
    xy = common.project(X, K)
    at = common.fetch(stack, xy)
    Ps, Ns, seen = at[:, 0:3], at[:, 3:6], at[:, 6] > 0.5
    # Depth where X's own camera ray crosses the seen pixel's tangent plane, kept within a
    # factor of the pixel's depth where that plane is nearly parallel to the ray.
    m = X / X[:, 2:3].clamp_min(1e-6)
    denom = (m * Ns).sum(1)
    z_plane = (Ps * Ns).sum(1) / torch.where(denom < -1e-3, denom, -1.0)
    z = torch.where(denom < -1e-3, z_plane.clamp(0.5 * Ps[:, 2], 2 * Ps[:, 2]), Ps[:, 2])
    # Where the ray from P meets that plane: the occluder's distance (the seen pixel's
    # distance where the ray runs along or away from the plane).
    v = X - P
    ray = v / v.norm(dim=1, keepdim=True).clamp_min(1e-12)
    toward = (ray * Ns).sum(1)
    dist = ((Ps - P) * Ns).sum(1) / torch.where(toward < -1e-3, toward, -1.0)
    dist = torch.where(toward < -1e-3, dist.clamp_min(0), (Ps - P).norm(dim=1))
    hit = common.inside(xy, h, w) & seen & (X[:, 2] > z) & (dist < radius) & (X[:, 2] > 0)
    return hit, at, dist


def shade(frame: Frame, p: SSDOParams) -> torch.Tensor:
    """(B, 3, H, W) directional occlusion of the frame's surfaces; 0 on background."""
    given = frame.effect_params
    do = DOParams(**{k: given[k] for k in ("radius", "envmap") if k in given})
    env = load(do.envmap, frame.device)
    image = env.filtered(p.samples - 1, p.resolution) if p.prefilter else env.image
    b, h, w = frame.shape
    P, Ns = frame["Ps"], frame["Ns"]  # (B, 3, H, W) camera space
    stack = screen(frame)
    t1, t2 = tangent_frame(Ns)
    rot = 2 * math.pi * common.interleaved_noise(h, w, frame.device)  # (1, 1, H, W)
    shift = common.interleaved_noise(w, h, frame.device).transpose(-1, -2)
    acc = torch.zeros_like(P)
    for i in range(p.samples):
        # ---- cosine-distributed direction: a spiral point of the unit disk lifted (Malley)
        r = math.sqrt((i + 0.5) / p.samples)
        phi = common.golden_angle(i) + rot
        lx, ly, lz = r * torch.cos(phi), r * torch.sin(phi), math.sqrt(max(0.0, 1 - r * r))
        d = t1 * lx + t2 * ly + Ns * lz  # (B, 3, H, W)
        # ---- visibility: stratified points along the direction, jittered per pixel
        jitter = torch.frac(shift + i * 0.6180339887)
        free = torch.ones_like(P[:, 0], dtype=torch.bool)
        for j in range(p.steps):
            t = do.radius * (j + jitter) / p.steps
            free &= ~hidden(stack, frame.K, P, P + t * d, do.radius)[0]
        acc = acc + free[:, None] * lookup(image, common.camera_to_world(d, frame.to_world))
    return common.depth_aware_blur(acc / p.samples, P, Ns, frame.mask, p.blur) * frame.mask


SPEC = BaselineSpec(
    name="ssdo",
    effect="do",
    citation="Ritschel, Grosch, Seidel 2009, Approximating dynamic global illumination in image "
    "space (i3D)",
    description="screen-space directional occlusion: depth-tested hemisphere samples bring "
    "the environment's radiance",
    params=SSDOParams,
    shade=shade,
    reads=("Ps", "Ns", "mask"),
    presets={"paper": {"samples": 100}, "raw": {"blur": 0}},
    ladder=(  # no raw rungs: the blur costs under the timing noise of 1 sample (350 ms on 2 cores)
        {"samples": 1},
        {"samples": 2},
        {"samples": 4},
        {"samples": 8},
        {"samples": 16},
        {"samples": 32},
        {"samples": 64},
        {"samples": 100},
        {"samples": 144},
        {"samples": 256},
    ),
)
