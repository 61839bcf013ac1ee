"""Screen-space indirect light, one diffuse bounce (Ritschel, Grosch and Seidel 2009, the
indirect part): sample points in the receiver's hemisphere within the GI radius, each projected
into the image; a point hidden behind the depth buffer makes the surface seen at its pixel a
sender, which sends its direct diffuse light Ldiff back.

The reference is the mean over cosine-distributed directions of Ldiff at the first surface
within the radius. RGS09 weight a sender by a form factor, Ldiff A cos_r cos_s / (pi d^2), with
the area A = pi r^2 / N; here A is the area the sender's direction sample stands for,
pi d^2 / (N cos_r cos_s), so each sender found brings Ldiff / N and the sum estimates the
reference's integral (the area form with pixel footprints, tried too, under-counts senders next
to the receiver and everything the camera sees only partly). Each direction gets `steps` points
stratified along it; its sender is the one hiding the first hidden point. A sender d away is
found with probability min(1, steps (1 - d / radius)) (a point must land behind it), which is
divided out, up to `max_weight`. Senders are assumed thick: what hides behind the depth buffer
is taken to be the visible surface in front of it, as in RGS09, and the per-pixel-rotated
estimate is denoised by a geometry-aware blur (`blur`), as RGS09 filter theirs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dsgen.assess.baselines import common
from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.assess.baselines.ssdo import hidden, screen, tangent_frame
from dsgen.effects.gi import GIParams

PLASTIC = 0.7548776662466927
"""1 / plastic number: a low-discrepancy step for the per-direction jitter."""


@dataclass(frozen=True)
class SSGIParams:
    directions: int = 8
    """Cosine-distributed directions per pixel."""
    steps: int = 8
    """Sample points per direction (the paper's same-time setting: a 12 x 12 pattern)."""
    max_weight: float = 4.0
    """Most a found sender is scaled by to undo its chance of being missed (1: never)."""
    blur: int = 2
    """Radius in pixels of the geometry-aware denoise over the per-pixel-rotated estimate, as
    RGS09 filter their interleaved samples; 0: the raw estimate."""

    def __post_init__(self):
        if self.directions < 1 or self.steps < 1:
            raise ValueError(f"directions and steps must be >= 1, got {self}")
        if not self.max_weight >= 1:
            raise ValueError(f"max_weight must be >= 1, got {self.max_weight}")
        if self.blur < 0:
            raise ValueError(f"ssgi: blur must be >= 0, got {self.blur}")


def shade(frame: Frame, p: SSGIParams) -> torch.Tensor:
    """(B, 3, H, W) one-bounce indirect irradiance over pi (before albedo); 0 on background."""
    radius = GIParams(**{k: v for k, v in frame.effect_params.items() if k == "radius"}).radius
    b, h, w = frame.shape
    P, Ns = frame["Ps"], frame["Ns"]  # (B, 3, H, W) camera space
    stack = screen(frame, "Ldiff")
    t1, t2 = tangent_frame(Ns)
    rot = 2 * math.pi * common.interleaved_noise(h, w, frame.device)  # (1, 1, H, W)
    shift = common.interleaved_noise(w, h, frame.device).transpose(-1, -2)
    acc = torch.zeros_like(P)
    for i in range(p.directions):
        # ---- cosine-distributed direction: a spiral point of the unit disk lifted (Malley)
        r = math.sqrt((i + 0.5) / p.directions)
        phi = common.golden_angle(i) + rot
        lz = math.sqrt(max(0.0, 1 - r * r))
        d = t1 * (r * torch.cos(phi)) + t2 * (r * torch.sin(phi)) + Ns * lz
        jitter = torch.frac(shift + i * PLASTIC)
        found = torch.zeros_like(P[:, 0], dtype=torch.bool)
        for j in range(p.steps):
            X = P + radius * (j + jitter) / p.steps * d
            hit, at, dist = hidden(stack, frame.K, P, X, radius)
            first = hit & ~found
            found |= first
            # ---- the sender hiding X: it must face the receiver
            v, Ny = at[:, 0:3] - P, at[:, 3:6]
            sends = first & ((v * Ny).sum(1) < 0)
            chance = (p.steps * (1 - dist / radius)).clamp(1 / p.max_weight, 1.0)
            weight = torch.where(sends, 1 / chance, 0.0)
            acc = acc + weight[:, None] * at[:, 7:10]
    return common.depth_aware_blur(acc / p.directions, P, Ns, frame.mask, p.blur) * frame.mask


SPEC = BaselineSpec(
    name="ssgi",
    effect="gi",
    citation="Ritschel, Grosch, Seidel 2009, Approximating dynamic global illumination in image "
    "space (i3D)",
    description="screen-space one-bounce indirect light: depth-tested hemisphere samples, the "
    "hiding pixels' diffuse light as senders",
    params=SSGIParams,
    shade=shade,
    reads=("Ps", "Ns", "Ldiff", "mask"),
    presets={"paper": {"directions": 12, "steps": 12}, "raw": {"blur": 0}},
    ladder=(  # no raw rungs: the blur costs under the timing noise of 2 x 2 (620 ms on 2 cores)
        {"directions": 2, "steps": 2},
        {"directions": 2, "steps": 4},
        {"directions": 4, "steps": 4},
        {"directions": 6, "steps": 6},
        {"directions": 8, "steps": 8},
        {"directions": 12, "steps": 12},
        {"directions": 16, "steps": 16},
        {"directions": 24, "steps": 16},
        {"directions": 32, "steps": 16},
    ),
)
