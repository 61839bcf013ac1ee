"""McGuire's motion blur reconstruction filter (McGuire, Hennessy, Bukowski, Osman 2012, "A
Reconstruction Filter for Plausible Motion Blur"): a gather along the dominant nearby velocity.

F holds each pixel's image motion over the exposure (direction in [0, pi), streak length in
pixels). A surface with displacement D sits at rest + (t - 1/2) D for t in [0, 1], so a pixel's
colour spreads over half the streak each way: the half-velocity V = (length / 2) (cos, sin),
x right and y down, clamped to the tile size k. Then:

1. TileMax: the largest V of each k x k tile; NeighborMax: the largest over 3 x 3 tiles, so every
   pixel knows the fastest motion that can reach it.
2. Per pixel X, `taps` samples Y along the NeighborMax velocity v_N, jittered, each classified
   by a soft depth test against X: a nearer Y spreads over X along its own streak (foreground
   blur), a farther Y shows through X's streak (background behind a moving X), and Y at X's
   depth is X's own moving layer.

The paper weights these cases with cones (a triangle point spread) and cylinders and returns
the weighted mean (`psf="cone"`). The reference's shutter is a box, so by default (`psf="box"`)
each sample weighs what it stands for under a box shutter: its share of the line times the
exposure share 1 / (2 |V|) per pixel of the streak that covers X (the paper's cylinder); the
nearer layer's total weight is its coverage alpha, composited over the weighted mean of X's
layer and what lies behind it. A half-plane sweeping over a still background then gets the
exact shutter average (v - x) / (2 v) at distance x from its edge. Every other sample follows
X's own velocity (`centre_velocity`, as in Jimenez 2014 and Guertin et al. 2014), so a surface
moving across the dominant motion still blurs along its own. Colours are read bilinearly at
the samples' positions, velocities and depths at the pixel containing them.
`psf="cone", centre_velocity=False` is the paper's filter (preset "paper").
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.assess.baselines.common import fetch, interleaved_noise, pixel_centres

FAR = 1e8
"""Depth given to background pixels: behind every surface, with finite arithmetic."""


@dataclass(frozen=True)
class McGuireMBParams:
    taps: int = 15
    """Samples S per pixel (the paper's S); for odd S the middle one, X itself, is read once."""
    max_radius: int = 16
    """k: the largest half-streak in pixels, also the tile size of TileMax."""
    soft_z: float = 0.05
    """Soft depth comparison extent, relative to depth: nearer by more than this is in front."""
    jitter: bool = True
    """Offset each pixel's samples by up to half a step (interleaved gradient noise), as the
    paper does: noise in place of ghost copies."""
    centre_velocity: bool = True
    """Take every other sample along X's own velocity (Jimenez 2014; Guertin et al. 2014)."""
    psf: str = "box"
    """Point spread along the streak: 'box' (the box shutter of the reference) or 'cone'
    (the paper's weights, verbatim)."""

    def __post_init__(self):
        if self.taps < 2:
            raise ValueError(f"taps must be >= 2, got {self.taps}")
        if self.max_radius < 1:
            raise ValueError(f"max_radius must be >= 1 pixel, got {self.max_radius}")
        if self.soft_z <= 0:
            raise ValueError(f"soft_z must be > 0, got {self.soft_z}")
        if self.psf not in ("box", "cone"):
            raise ValueError(f"psf must be 'box' or 'cone', got {self.psf!r}")


def half_velocity(Fm: torch.Tensor, k: float) -> torch.Tensor:
    """(B, 2, H, W) half-velocity in pixels (x right, y down) of polar motion F (B, 2, H, W):
    direction from +x towards +y, total streak length; clamped to length k."""
    angle, half = Fm[:, 0:1], (Fm[:, 1:2] * 0.5).clamp(0.0, k)
    return torch.cat([torch.cos(angle), torch.sin(angle)], 1) * half


def max_velocity(V: torch.Tensor, kernel: int, stride: int) -> torch.Tensor:
    """The velocity of largest magnitude in each pooling window of V (B, 2, H, W)."""
    b, _, h, w = V.shape
    speed = V[:, 0:1].square() + V[:, 1:2].square()
    _, idx = F.max_pool2d(
        speed, kernel, stride, padding=kernel // 2 if stride == 1 else 0,
        ceil_mode=stride > 1, return_indices=True,
    )  # fmt: skip
    flat = idx.flatten(1)
    picked = [torch.gather(V[:, c].flatten(1), 1, flat) for c in range(2)]
    return torch.stack(picked, 1).view(b, 2, *idx.shape[-2:])


def neighbour_max(V: torch.Tensor, k: int) -> torch.Tensor:
    """(B, 2, H, W): the dominant velocity within reach of each pixel: TileMax over k x k
    tiles, then the largest over each 3 x 3 tile neighbourhood, back at full resolution."""
    h, w = V.shape[-2:]
    tiles = max_velocity(V, k, k)
    tiles = max_velocity(tiles, 3, 1)
    return tiles.repeat_interleave(k, -2).repeat_interleave(k, -1)[..., :h, :w]


def length(v: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) length of 2-vectors v (B, 2, H, W) (torch.norm over channels is slow on CPU)."""
    return torch.sqrt(v[:, 0:1].square() + v[:, 1:2].square())


def soft_depth_compare(za: torch.Tensor, zb: torch.Tensor, extent: float) -> torch.Tensor:
    """1 where depth za is nearer than zb, falling to 0 once za is farther by `extent` x depth."""
    return (1.0 - (za - zb) / (extent * torch.minimum(za, zb))).clamp(0.0, 1.0)


def cone(d: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
    return (1.0 - d / speed).clamp(0.0, 1.0)


def cylinder(d: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
    """1 inside the streak |d| < speed, with the paper's soft 10 % edge."""
    x = ((d - 0.95 * speed) / (0.1 * speed)).clamp(0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def reconstruct(
    L: torch.Tensor, V: torch.Tensor, z: torch.Tensor, p: McGuireMBParams
) -> torch.Tensor:
    """Motion-blurred L (B, C, H, W) from half-velocities V (B, 2, H, W, pixels) and depths z
    (B, 1, H, W): (B, C, H, W)."""
    h, w = L.shape[-2:]
    k = p.max_radius
    vN = neighbour_max(V, k)  # (B, 2, H, W)
    speed_N = length(vN)
    speed_X = length(V).clamp(0.5, k)  # the paper's clamp to [1/2, k]
    # X's own streak at its clamped length, for the samples that follow it
    V_own = V * (speed_X / length(V).clamp_min(1e-6))
    xy = pixel_centres(h, w, L.device)
    j = interleaved_noise(h, w, L.device) - 0.5 if p.jitter else 0.0
    zV = torch.cat([z, V], 1)
    # each sample stands for `spacing` of its line's length (t in (-1, 1)); with two lines
    # each is sampled half as densely, and X's layer averages the two estimates
    spacing = 2.0 / (p.taps + 1.0)
    front_spacing = spacing * (2.0 if p.centre_velocity else 1.0)
    box = p.psf == "box"

    weight = (0.5 if box else 1.0) / speed_X  # X itself (one pixel of its own streak)
    C_X = L
    if box:
        # X's pixel along its streak: the mean of the bilinear image over it, as the samples
        # read it elsewhere (+-1/4 px gives it exactly); a still pixel is its own colour
        o = V * (length(V).clamp(max=0.5) / 2) / speed_X
        C_X = 0.5 * (fetch(L, xy + o, "bilinear") + fetch(L, xy - o, "bilinear"))
    total = weight * C_X
    w_front = torch.zeros_like(weight)
    sum_front = torch.zeros_like(L)
    centre = (p.taps - 1) // 2 if p.taps % 2 else -1
    for i in range(p.taps):
        if i == centre:
            continue
        own = p.centre_velocity and i % 2 == 1
        line = V_own if own else vN
        t = -1.0 + 2.0 * (i + j + 1.0) / (p.taps + 1.0)  # in (-1, 1)
        Y = xy + line * t  # (B, 2, H, W)
        d = length(Y - xy)
        z_Y, V_Y = fetch(zV, Y).split((1, 2), 1)
        speed_Y = length(V_Y).clamp(0.5, k)
        f = soft_depth_compare(z_Y, z, p.soft_z)  # Y not behind X
        b = soft_depth_compare(z, z_Y, p.soft_z)  # Y not in front of X
        C_Y = fetch(L, Y, "bilinear")
        if not box:
            a = f * cone(d, speed_Y) + b * cone(d, speed_X)
            a = a + 2.0 * cylinder(d, speed_Y) * cylinder(d, speed_X)
            weight, total = weight + a, total + a * C_Y
            continue
        span = speed_X if own else speed_N
        span = span * (d >= 0.5)  # within X's own pixel, X stands for itself
        spread = cylinder(d, speed_Y) / (2 * speed_Y)  # Y's exposure share over X, per pixel
        shows = cylinder(d, speed_X) / (2 * speed_X)  # Y seen through X's streak, per pixel
        a = spacing * span * ((f + b - 1) * spread + (1 - f) * shows)  # X's layer, behind it
        weight, total = weight + a, total + a * C_Y
        if not own:
            a = front_spacing * span * (1 - b) * spread  # a nearer layer moving over X
            w_front, sum_front = w_front + a, sum_front + a * C_Y
    out = total / weight
    if box:
        alpha = w_front.clamp(max=1.0)
        out = alpha * sum_front / w_front.clamp_min(1e-12) + (1 - alpha) * out
    # no motion reaches X by more than half a pixel: the still image, exactly
    return torch.where(speed_N <= 0.51, L, out)


def shade(frame: Frame, p: McGuireMBParams) -> torch.Tensor:
    hit = frame.mask
    V = torch.where(hit, half_velocity(frame["F"], p.max_radius), torch.zeros_like(frame["F"]))
    z = torch.where(hit, frame["Ds"].clamp_min(1e-6), torch.full_like(frame["Ds"], FAR))
    return reconstruct(frame["L"][:, :3], V, z, p)


SPEC = BaselineSpec(
    name="mcguire-mb",
    effect="mb",
    citation="McGuire, Hennessy, Bukowski, Osman 2012, A Reconstruction Filter for Plausible "
    "Motion Blur",
    description="TileMax/NeighborMax velocities, depth-aware gather of L along the dominant motion",
    params=McGuireMBParams,
    shade=shade,
    reads=("F", "L", "Ds", "mask"),
    presets={"paper": {"taps": 15, "psf": "cone", "centre_velocity": False}},
    ladder=tuple({"taps": n} for n in (5, 7, 11, 15, 23, 31, 47, 63)),
)
