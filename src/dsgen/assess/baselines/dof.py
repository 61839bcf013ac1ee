"""Gather depth of field: a post-process scatter-as-gather blur with near and far fields, in the
style of games (Jimenez 2014, "Next generation post processing in Call of Duty: Advanced
Warfare"; McGuire 2011 near/far fields).

Every pixel q scatters its colour L over a disk of its CoC radius r_q = |DfocalB| with density
1 / (pi r_q^2); a pixel p gathers that scatter on golden-angle spirals in two fields:

- far field (its own surface and what lies behind it): `taps` samples on a disk of p's own
  radius r_p. Taps at p's depth add their scatter, whose sum is p's layer's coverage; taps
  behind p fill in where that falls short of 1 (p's silhouette), those within min(r_q, r_p)
  preferred, and nothing else: p's surface hides them (no blurry background over a sharp
  foreground).
- near field (nearer surfaces bleeding over p): `taps` samples on a disk of the largest CoC
  that can reach p (a tile-max dilation); their scatter gives a coverage alpha, composited over
  the far field, so a blurry foreground turns translucent over a sharp background.

The background (mask 0) is black and infinitely far, in focus on the image (CoC 0): only
foreground blur spills onto it, as in the thin-lens reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.assess.baselines.common import fetch, golden_angle, interleaved_noise, pixel_centres

FAR = 1e8
"""Depth given to background pixels: behind every surface, with finite arithmetic."""


@dataclass(frozen=True)
class GatherDoFParams:
    taps: int = 32
    """Spiral samples per field (far and near): the cost is about 2 * taps fetches a pixel."""
    max_radius: float = 32.0
    """Largest CoC radius in pixels the gather reaches; larger CoCs are clamped to it (a sparse
    spiral over a wider disk costs more in sampling error than the missing blur)."""
    depth_tolerance: float = 0.1
    """Relative depth difference within which a tap counts as the pixel's own surface."""
    jitter: bool = False
    """Rotate each pixel's spiral by interleaved gradient noise: noise instead of ghost copies
    of bright spots; off by default: SSIM punishes the noise more (0.882 vs 0.889 on bl/dof)."""

    def __post_init__(self):
        if self.taps < 1:
            raise ValueError(f"taps must be >= 1, got {self.taps}")
        if self.max_radius < 0.5:
            raise ValueError(f"max_radius must be >= 0.5 pixels, got {self.max_radius}")
        if self.depth_tolerance <= 0:
            raise ValueError(f"depth_tolerance must be > 0, got {self.depth_tolerance}")


def reach(r: torch.Tensor, max_radius: float) -> torch.Tensor:
    """(B, 1, H, W): an upper bound of the CoC radius r_q (B, 1, H, W) of any q whose disk may
    cover p (|p - q| <= r_q), continuous in p so that the near field shows no tile seams.
    Radii in (s/2, s] (s = 1, 2, 4, ...) reach at most two s x s tiles away: pooled over tiles,
    dilated by three (one more than needed) and interpolated bilinearly, every pixel's value
    mixes tiles whose dilation covers its own tile's reach."""
    h, w = r.shape[-2:]
    R = r.clone()
    s = 1
    while True:
        band = torch.where((r > s / 2) & (r <= s), r, torch.zeros_like(r))
        if s == 1:
            R = torch.maximum(R, F.max_pool2d(band, 5, 1, 2))
        else:
            tiles = F.max_pool2d(band, s, s, ceil_mode=True)
            tiles = F.max_pool2d(tiles, 7, 1, 3)
            th, tw = tiles.shape[-2:]
            up = F.interpolate(tiles, (th * s, tw * s), mode="bilinear", align_corners=False)
            R = torch.maximum(R, up[..., :h, :w])
        if s >= max_radius:
            return R
        s *= 2


def coverage(r: torch.Tensor, d: torch.Tensor | float) -> torch.Tensor:
    """Share of the pixel at distance d (pixels) inside a disk of radius r: a one-pixel ramp."""
    return (r - d + 0.5).clamp(0.0, 1.0)


def density(r: torch.Tensor) -> torch.Tensor:
    """Scatter density per pixel of a disk of radius r; a sharp pixel covers just itself."""
    return 1.0 / (math.pi * r * r).clamp_min(1.0)


def depth_classes(z_q: torch.Tensor, z_p: torch.Tensor, tol: float):
    """(front, same, behind) shares of taps at depth z_q seen from p at z_p: soft over one
    tolerance band so the split does not flicker on slanted surfaces."""
    rel = (z_q - z_p) / z_p
    front = ((-rel - tol) / tol).clamp(0.0, 1.0)
    behind = ((rel - tol) / tol).clamp(0.0, 1.0)
    return front, 1.0 - front - behind, behind


def gather(L: torch.Tensor, r: torch.Tensor, z: torch.Tensor, p: GatherDoFParams) -> torch.Tensor:
    """Depth of field of the pinhole image L (B, C, H, W) with CoC radii r and depths z
    (B, 1, H, W, pixels and metres): (B, C, H, W)."""
    b, _, h, w = L.shape
    R = reach(r, p.max_radius)  # (B, 1, H, W) near-field radius
    xy = pixel_centres(h, w, L.device)  # (1, 2, H, W)
    if p.jitter:
        phi = 2 * math.pi * interleaved_noise(h, w, L.device)[:, 0]
    else:
        phi = torch.zeros(1, h, w, device=L.device)
    cos_phi, sin_phi = torch.cos(phi)[:, None], torch.sin(phi)[:, None]
    rz = torch.cat([r, z], 1)
    r_p, z_p = r, z

    def tap(i: int, radius: torch.Tensor):
        """Colour, CoC and depth of spiral tap i of `taps` on disks of `radius`, and |offset|."""
        rho, theta = math.sqrt((i + 0.5) / p.taps), golden_angle(i)
        c, s = math.cos(theta), math.sin(theta)
        d = rho * radius  # (B, 1, H, W)
        off = torch.cat([c * cos_phi - s * sin_phi, s * cos_phi + c * sin_phi], 1) * d
        q = xy + off
        L_q = fetch(L, q, "bilinear")
        r_q, z_q = fetch(rz, q).split(1, 1)
        return L_q, r_q, z_q, d

    # ---- far field: p's own surface and what its disk uncovers behind it -------------------
    own = r_p + 0.5
    area = ((math.pi * own * own - 1.0) / p.taps).clamp_min(0.0)  # per tap; p itself is one
    w_self = density(r_p)  # p's own pixel, always covered by its own disk
    sum_self = w_self * L
    w_back = torch.zeros_like(r_p)
    sum_back = torch.zeros_like(L)
    for i in range(p.taps):
        L_q, r_q, z_q, d = tap(i, own)
        _, same, behind = depth_classes(z_q, z_p, p.depth_tolerance)
        ws = same * coverage(r_q, d) * density(r_q) * area
        wb = behind * (coverage(torch.minimum(r_q, r_p), d) + 1e-3)
        w_self, sum_self = w_self + ws, sum_self + ws * L_q
        w_back, sum_back = w_back + wb, sum_back + wb * L_q
    S = sum_self / w_self
    a_self = torch.where(w_back > 0, w_self.clamp(max=1.0), torch.ones_like(w_self))
    far = a_self * S + (1 - a_self) * sum_back / w_back.clamp_min(1e-12)

    # ---- near field: blurrier surfaces in front of p spill over it ------------------------
    near = R + 0.5
    area = math.pi * near * near / p.taps
    w_front = torch.zeros_like(r_p)
    sum_front = torch.zeros_like(L)
    for i in range(p.taps):
        L_q, r_q, z_q, d = tap(i, near)
        front, _, _ = depth_classes(z_q, z_p, p.depth_tolerance)
        wf = front * coverage(r_q, d) * density(r_q) * area
        w_front, sum_front = w_front + wf, sum_front + wf * L_q
    a_front = w_front.clamp(max=1.0)
    out = a_front * sum_front / w_front.clamp_min(1e-12) + (1 - a_front) * far

    # a CoC under half a pixel stays inside its pixel: the pinhole image, exactly
    return torch.where(R < 0.5, L, out)


def blur(frame: Frame, image: torch.Tensor, p: GatherDoFParams) -> torch.Tensor:
    """`image` (B, C, H, W), the pinhole view of the frame, through the lens its DfocalB
    describes: (B, C, H, W)."""
    hit = frame.mask
    r = torch.where(hit, frame["DfocalB"].abs(), torch.zeros_like(frame["Ds"]))
    r = r.clamp(max=p.max_radius)
    z = torch.where(hit, frame["Ds"].clamp_min(1e-6), torch.full_like(r, FAR))
    return gather(image, r, z, p)


def shade(frame: Frame, p: GatherDoFParams) -> torch.Tensor:
    return blur(frame, frame["L"][:, :3], p)


SPEC = BaselineSpec(
    name="gather-dof",
    effect="dof",
    citation="Jimenez 2014, Next generation post processing in Call of Duty: Advanced Warfare",
    description="scatter-as-gather disk blur of L by |DfocalB|: depth-aware far field, "
    "near field composited by coverage",
    params=GatherDoFParams,
    shade=shade,
    reads=("DfocalB", "Ds", "L", "mask"),
    presets={"fast": {"taps": 16}, "quality": {"taps": 64}},
    ladder=tuple({"taps": n} for n in (8, 12, 16, 24, 32, 48, 64, 128)),
)
