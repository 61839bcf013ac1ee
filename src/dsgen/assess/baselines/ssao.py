"""Normal-oriented hemisphere SSAO (Crytek/Mittring 2007 in the form Chapman and LearnOpenGL
popularised): kernel points in the normal's hemisphere, scaled by the effect radius and rotated
per pixel; a point is occluded when the depth buffer at its pixel lies in front of it, weighted
by a range check that fades occluders far in depth from the shaded point. The depth compared is
by default that pixel's surface at the point's own sub-pixel position (its tangent plane), so
that flat surfaces seen at grazing angles do not occlude themselves. As shipped, the noise of
the per-pixel rotation is then blurred away, here by a depth-aware blur (`blur`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dsgen.assess.baselines import common
from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.assess.baselines.gtao import ao_params, dot, normalize


@dataclass(frozen=True)
class SSAOParams:
    samples: int = 16
    """Kernel points per pixel."""
    bias: float = 0.025
    """Depth margin, as a share of the radius, before a sample counts as occluded."""
    tangent_depth: bool = True
    """Depth at a kernel point's own sub-pixel position, from the tangent plane (Ps, Ns) of the
    pixel it falls in, instead of the pixel centre's depth: flat surfaces then never occlude
    themselves at grazing angles, where depth changes by more than the bias across a pixel."""
    min_scale: float = 0.1
    """Shortest kernel point, as a share of the radius; lengths grow quadratically to 1 so
    that points cluster near the shaded point."""
    blur: int = 2
    """Radius in pixels of the depth-aware denoise run over the noisy estimate, as the shader
    ships it (the blur over SSAO's noise tile); 0: the raw per-pixel-rotated estimate."""

    def __post_init__(self):
        if self.samples < 1:
            raise ValueError(f"ssao: samples must be >= 1, got {self.samples}")
        if not 0 <= self.bias < 1 or not 0 < self.min_scale <= 1:
            raise ValueError(
                f"ssao: bias must lie in [0, 1) and min_scale in (0, 1], "
                f"got {self.bias}, {self.min_scale}"
            )
        if self.blur < 0:
            raise ValueError(f"ssao: blur must be >= 0, got {self.blur}")


def radical_inverse(i: int) -> float:
    """Van der Corput's base-2 radical inverse of i, in [0, 1)."""
    x, f = 0.0, 0.5
    while i:
        x += f * (i & 1)
        i >>= 1
        f /= 2
    return x


def kernel(n: int, weighting: str, min_scale: float) -> list[tuple[float, float, float]]:
    """n points in the unit hemisphere around +z: directions stratified by the reference's
    weighting (cosine: Malley's projected disk; uniform: equal solid angle) on a golden-angle
    spiral, lengths from an independent sequence, min_scale + (1 - min_scale) v^2."""
    points = []
    for i in range(n):
        u = (i + 0.5) / n
        z = math.sqrt(1 - u) if weighting == "cosine" else 1 - u
        s = math.sqrt(max(1 - z * z, 0.0))
        a = common.golden_angle(i)
        v = radical_inverse(i) + 0.5 / n
        length = min_scale + (1 - min_scale) * v * v
        points.append((length * s * math.cos(a), length * s * math.sin(a), length * z))
    return points


def frame_about(N: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two unit tangents (B, 3, H, W) completing unit normals N to an orthonormal basis
    (Duff et al. 2017, continuous except where N.z changes sign)."""
    x, y, z = N.unbind(1)
    sign = torch.where(z >= 0, 1.0, -1.0)
    a = -1 / (sign + z)
    bb = x * y * a
    t1 = torch.stack([1 + sign * x * x * a, sign * bb, -sign * x], 1)
    t2 = torch.stack([bb, sign + y * y * a, -y], 1)
    return t1, t2


def shade(frame: Frame, p: SSAOParams) -> torch.Tensor:
    """(B, 1, H, W) AO in [0, 1], 1 on background."""
    radius, weighting = ao_params(frame)
    Ps, mask = frame["Ps"], frame.mask  # (B, 1, H, W) bool
    b, h, w = frame.shape
    dev = frame.device
    N = normalize(frame["Ns"])
    t1, t2 = frame_about(N)
    # per-pixel rotation of the kernel about the normal
    psi = 2 * math.pi * common.interleaved_noise(h, w, dev)  # (1, 1, H, W)
    tx = torch.cos(psi) * t1 + torch.sin(psi) * t2
    ty = torch.cos(psi) * t2 - torch.sin(psi) * t1
    G = torch.cat([Ps, frame["mask"], N], 1)

    occlusion = torch.zeros(b, h, w, device=dev)
    for kx, ky, kz in kernel(p.samples, weighting, p.min_scale):
        S = Ps + radius * (kx * tx + ky * ty + kz * N)  # (B, 3, H, W) kernel point
        xy = common.project(S, frame.K)
        Q = common.fetch(G, xy)
        valid = common.inside(xy, h, w) & (Q[:, 3] > 0.5) & (S[:, 2] > 1e-6)
        depth = Q[:, 2]
        if p.tangent_depth:
            # where S's camera ray meets the plane through Q with normal NQ; a ray that never
            # meets it in front of the camera passes over the surface
            NQ_Q, NQ_S = dot(Q[:, 4:7], Q[:, :3]), dot(Q[:, 4:7], S)
            meets = NQ_S < 0
            depth = torch.where(meets, S[:, 2] * NQ_Q / torch.where(meets, NQ_S, -1.0), math.inf)
        in_front = depth < S[:, 2] - p.bias * radius
        # range check: occluders farther in depth from Ps than the radius fade out
        x = (radius / (Ps[:, 2] - Q[:, 2]).abs().clamp_min(1e-6)).clamp(0, 1)
        occlusion += (valid & in_front) * x * x * (3 - 2 * x)
    ao = 1 - occlusion / p.samples
    ao = common.depth_aware_blur(ao[:, None], Ps, N, mask, p.blur)
    return torch.where(mask, ao, torch.ones_like(ao))


SPEC = BaselineSpec(
    name="ssao",
    effect="ao",
    citation="Mittring 2007, Finding next gen: CryEngine 2; normal-oriented hemisphere form "
    "after Chapman 2011 / LearnOpenGL",
    description="hemisphere kernel around the normal, points tested against the depth buffer",
    params=SSAOParams,
    shade=shade,
    reads=("Ns", "Ps", "mask"),
    presets={"learnopengl": {"samples": 64}, "raw": {"blur": 0}},
    ladder=(  # the cheapest rungs trade the blur for time, so a CPU network's time can be met
        {"samples": 2, "blur": 0},
        {"samples": 2, "blur": 1},
        *({"samples": n} for n in (2, 4, 8, 12, 16, 24, 32, 48, 64)),
    ),
)
