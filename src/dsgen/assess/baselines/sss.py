"""Separable sub-surface scattering (Jimenez et al. 2015): the diffusion profile applied as a
horizontal then a vertical 1-D blur of L, each colour channel with its own width d f / Ds, taps
whose depth differs from the centre's falling back to the centre colour (follow-surface).

Choices, and what differs from the original:
- The 1-D kernel is the exact projection of the Christensen-Burley profile R(r) onto a line,
  P(x) = (K0(|x|/d) + K0(|x|/(3d))) / (4 pi d) (K0: modified Bessel function), so the two
  passes have the profile's marginals and second moments. Taps crowd towards the centre
  (Jimenez's quadratic spacing) over the radius that holds `energy` of R; a tap weighs P's mass
  over its cell. Jimenez's follow-surface lerp is kept, its strength in units of d.
- The network sees no albedo, so d = Rscatt / s(A) assumes one albedo A for all pixels, and no
  object ids, so the depth test is what keeps light from crossing to another object.
- Energy, as the reference counts it. Light from the background and from beyond the image is
  lost (Jimenez's stencil would keep it). And with `footprint`, the blur is scaled by the
  reference's kernel sum for the receiver's tangent plane: the reference sums R point-sampled
  at the other pixels times their area plus a self term (R's mass over a disk of the pixel's
  area), which keeps 94-98 % of L on a fronto-parallel plane and, on oblique ones, whose pixels
  are long and thin, up to twice L. That sum is tabulated once over the pixel footprint's two
  axes in units of d; the footprint comes from Ps differences on the side that changes depth
  less. On the rendered test scenes this term is most of the gain over L.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.effects import burley
from dsgen.effects.base import make_params
from dsgen.effects.sss import SPEC as EFFECT
from dsgen.effects.sss import SSSParams


@dataclass(frozen=True)
class SeparableSSSParams:
    taps: int = 17
    """Taps per 1-D pass, odd (the centre tap and pairs around it); two passes per frame."""
    follow_surface: float = 1.0
    """Follow-surface strength: a tap keeps 1 - clamp(follow_surface |D_tap - D| / d, 0, 1) of
    its colour and takes the centre colour for the rest; 0 blurs in the screen plane (Jimenez
    without SSSS_FOLLOW_SURFACE)."""
    albedo: float = 0.2
    """The albedo assumed in d = Rscatt / s(albedo); the network inputs carry no Rdiff. 0.2 is
    the median Rdiff of the rendered test scenes (random materials times textures), whose
    s(0.2) = 3.16 is also the geometric mean of s(Rdiff) there."""
    footprint: bool = True
    """Scale by the reference's kernel sum for the pixel footprint (see the module doc);
    False keeps Jimenez's energy-preserving blur."""
    spacing: float = 2.0
    """Exponent of the tap spacing (Jimenez: 2): offsets range * t^spacing for t in [0, 1]."""

    def __post_init__(self):
        if self.taps < 3 or self.taps % 2 == 0:
            raise ValueError(f"taps must be odd and at least 3, got {self.taps}")
        if self.follow_surface < 0:
            raise ValueError(f"follow_surface must be >= 0, got {self.follow_surface}")
        if not 0 <= self.albedo <= 1:
            raise ValueError(f"albedo must be in [0, 1], got {self.albedo}")
        if self.spacing < 1:
            raise ValueError(f"spacing must be >= 1, got {self.spacing}")


# ---------------- the 1-D kernel ----------------


def projected_profile(u: torch.Tensor) -> torch.Tensor:
    """Christensen-Burley R integrated along a line at distance |u| (units of d): the 1-D density
    (K0(|u|) + K0(|u|/3)) / (4 pi), whose integral over the real line is 1."""
    u = u.abs()
    k0 = torch.special.modified_bessel_k0
    return (k0(u) + k0(u / 3)) / (4 * math.pi)


def projected_cdf(u: torch.Tensor, n: int = 16384) -> torch.Tensor:
    """Mass of `projected_profile` over [0, u], u >= 0 (float64): K0's log singularity at 0 is
    removed by integrating over v = sqrt(u), where the integrand 2 v P(v^2) is smooth."""
    v = torch.linspace(0, 1, n + 1, dtype=torch.float64)[None] * u.sqrt()[:, None]
    f = 2 * v * projected_profile(v.square())
    f[:, 0] = 0  # v P(v^2) -> 0 as v -> 0
    return torch.trapezoid(f, v, dim=1)


@functools.lru_cache(maxsize=64)
def kernel(taps: int, spacing: float, energy: float) -> tuple[tuple[float, ...], ...]:
    """(offsets, weights) of the 1-D kernel in units of d: offsets +-range * t^spacing for t on
    a uniform grid of [-1, 1], range the radius holding `energy` of the 2-D profile; a weight is
    the projected profile's mass between the midpoints to the neighbouring taps (the outer
    cells end at +-range), normalised to sum 1."""
    reach = float(burley.radius_for_energy(energy, 1.0))
    t = torch.linspace(-1, 1, taps, dtype=torch.float64)
    o = reach * t.sign() * t.abs() ** spacing
    edges = torch.cat([o[:1], (o[1:] + o[:-1]) / 2, o[-1:]])
    signed = edges.sign() * projected_cdf(edges.abs())
    w = signed[1:] - signed[:-1]
    w = w / w.sum()
    return tuple(o.tolist()), tuple(w.tolist())


# ---------------- the footprint energy ----------------

TABLE_LOG_ALPHA = (-7.0, 8.0)
"""log2 range of the footprint's short axis over d in the energy table (clamped beyond)."""
TABLE_LOG_ELONGATION = (0.0, 5.0)
"""log2 range of long over short axis (the reference clamps cos >= 0.05: at most 20)."""


def _rect_mass(hx: np.ndarray, hy: np.ndarray, n: int = 256) -> np.ndarray:
    """Mass of the 2-D profile (d = 1) over rectangles [-hx, hx] x [-hy, hy] (polar quadrature:
    the radial CDF at the boundary, averaged over angle)."""
    phi = (np.arange(n) + 0.5) * (np.pi / 2 / n)
    r = np.minimum(hx[..., None] / np.cos(phi), hy[..., None] / np.sin(phi))
    return burley.profile_cdf(r, 1.0).mean(-1)


@functools.lru_cache(maxsize=8)
def energy_table(window: int, size: int = 64, near: int = 4) -> np.ndarray:
    """(size, size) float32: the reference's kernel sum for a receiver on a plane whose pixels
    are alpha x beta rectangles (units of d), rows over log2(alpha), columns over
    log2(beta / alpha) (ranges TABLE_LOG_*): self term profile_cdf(sqrt(alpha beta / pi)) plus
    point samples R(r) alpha beta of the (2 near + 1)^2 - 1 nearest pixels plus the continuous
    mass of the rest of the `window` x `window` pixel square (+-window pixels)."""
    la = np.linspace(*TABLE_LOG_ALPHA, size)
    le = np.linspace(*TABLE_LOG_ELONGATION, size)
    alpha = (2.0**la)[:, None] * np.ones(size)
    beta = alpha * (2.0**le)[None, :]
    area = alpha * beta
    total = burley.profile_cdf(np.sqrt(area / np.pi), 1.0)
    for u in range(-near, near + 1):
        for v in range(-near, near + 1):
            if u or v:
                total = total + burley.profile(np.hypot(u * alpha, v * beta), 1.0) * area
    far = _rect_mass((window + 0.5) * alpha, (window + 0.5) * beta)
    far -= _rect_mass((near + 0.5) * alpha, (near + 0.5) * beta)
    return (total + np.maximum(far, 0)).astype(np.float32)


def _one_sided(P: torch.Tensor, M: torch.Tensor, dim: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 3, H, W) step of Ps to the next pixel along image axis `dim` (3: x, 2: y), from the
    side whose depth changes less (so an edge does not bend the tangent plane), and (B, 1, H, W)
    whether either side lies on the surface."""
    pad = [0, 0, 0, 0]
    pad[2 * (3 - dim)], pad[2 * (3 - dim) + 1] = 1, 1
    Pp, Mp = F.pad(P, pad), F.pad(M, pad)
    n = P.shape[dim]
    fwd = Pp.narrow(dim, 2, n) - P
    bwd = P - Pp.narrow(dim, 0, n)
    ok_f = (Mp.narrow(dim, 2, n) * M) > 0
    ok_b = (Mp.narrow(dim, 0, n) * M) > 0
    use_f = ok_f & (~ok_b | (fwd[:, 2:].abs() < bwd[:, 2:].abs()))
    return torch.where(use_f, fwd, bwd), ok_f | ok_b


def footprint(P: torch.Tensor, M: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """(B, 2, H, W) short and long axis, metres, of the parallelogram a pixel covers on its
    tangent plane, from one-sided Ps differences; where a pixel has no neighbour on its surface,
    the fronto-parallel square; the area is clamped at 20 times that square's (as the
    reference clamps cos >= 0.05)."""
    ex, okx = _one_sided(P, M, 3)
    ey, oky = _one_sided(P, M, 2)
    b = P.shape[0]
    z = P[:, 2:].clamp_min(1e-6)
    fronto = torch.cat([z / K[:, 0, 0].view(b, 1, 1, 1), z / K[:, 1, 1].view(b, 1, 1, 1)], 1)
    # Principal axes of the metric [[ex.ex, ex.ey], [ex.ey, ey.ey]] of the pixel lattice.
    a = (ex * ex).sum(1, keepdim=True)
    c = (ey * ey).sum(1, keepdim=True)
    bb = (ex * ey).sum(1, keepdim=True)
    a = torch.where(okx, a, fronto[:, :1].square())
    c = torch.where(oky, c, fronto[:, 1:].square())
    bb = torch.where(okx & oky, bb, 0.0)
    root = (((a - c) / 2).square() + bb.square()).sqrt()
    short = ((a + c) / 2 - root).clamp_min(0).sqrt()
    area = (a * c - bb.square()).clamp_min(0).sqrt()
    z3 = z.square() * z / P.norm(dim=1, keepdim=True).clamp_min(1e-6)
    area = area.clamp(max=20 * z3 / (K[:, 0, 0] * K[:, 1, 1]).view(b, 1, 1, 1))
    short = torch.minimum(short, area.sqrt()).clamp_min(1e-9)
    return torch.cat([short, (area / short).clamp_min(short)], 1)


def footprint_energy(axes: torch.Tensor, d: torch.Tensor, window: int) -> torch.Tensor:
    """(N, H, W) the reference's kernel sum for footprint axes (N, 2, H, W) and d (N, H, W)."""
    table = torch.from_numpy(energy_table(window)).to(axes.device)[None, None]
    la = torch.log2(axes[:, 0] / d.clamp_min(1e-12))
    le = torch.log2(axes[:, 1] / axes[:, 0])
    # grid_sample: x indexes columns (elongation), y rows (short axis), both in [-1, 1].
    gx = (le - TABLE_LOG_ELONGATION[0]) / (TABLE_LOG_ELONGATION[1] - TABLE_LOG_ELONGATION[0])
    gy = (la - TABLE_LOG_ALPHA[0]) / (TABLE_LOG_ALPHA[1] - TABLE_LOG_ALPHA[0])
    grid = torch.stack([gx * 2 - 1, gy * 2 - 1], -1)
    n = axes.shape[0]
    return F.grid_sample(
        table.expand(n, -1, -1, -1), grid, "bilinear", "border", align_corners=True
    )[:, 0]


# ---------------- the passes ----------------


def _pass(
    C: torch.Tensor,
    D: torch.Tensor,
    M: torch.Tensor,
    d: torch.Tensor,
    d_px: torch.Tensor,
    axis: int,
    p: SeparableSSSParams,
    offsets: tuple[float, ...],
    weights: tuple[float, ...],
    limit_px: float,
) -> torch.Tensor:
    """One 1-D blur of C along image x (axis 0) or y (axis 1).

    C (N, 1, H, W) one colour channel per batch row; D, M (N, 1, H, W) depth and mask (0 off
    the surface); d (N, H, W) mean free path, metres, d_px its screen size along the axis.
    Light from the background and from beyond the image is lost, as in the reference; a tap on
    another surface (depth test) or beyond the reference's window falls back to the centre.
    Taps read the pixel they fall in (Jimenez filters bilinearly): the reference sums pixel
    centres, and bilinear taps would add a tent's 1/6 px^2 of variance to kernels often under
    a pixel wide."""
    n, _, h, w = C.shape
    dim = 3 - axis  # tensor dimension of the image axis
    size = C.shape[dim]
    shape = (1, w) if axis == 0 else (h, 1)
    pos = torch.arange(size, device=C.device, dtype=C.dtype).view(shape) + 0.5  # pixel centres
    src = torch.cat([C * M, D * M, M], 1)  # (N, 3, H, W)
    centre, depth = C[:, 0], D[:, 0]
    strength = p.follow_surface / d.clamp_min(1e-12)
    widest = float(d_px.max()) if d_px.numel() else 0.0
    # Accumulated as the centre plus weighted differences: taps that read the centre add 0.
    out = centre.clone()
    for o, wk in zip(offsets, weights, strict=True):
        if o == 0:
            continue
        step = d_px * o  # (N, H, W) pixels
        j = (pos + step).floor_()  # the pixel the tap falls in
        jc = j.clamp(0, size - 1)
        index = jc.long()[:, None].expand(n, 3, h, w)
        Ct, Dt, Mt = torch.gather(src, dim, index).unbind(1)
        # Follow-surface: a depth step of about d / follow_surface means another surface, whose
        # share s of the tap takes the centre colour (Dt, Ct are 0 off the surface).
        s = ((Dt - depth * Mt).abs_() * strength).clamp_(max=1)
        v = Ct + s * (Mt * centre - Ct)
        v = torch.where(jc == j, v, 0.0) - centre  # beyond the image: lost
        if abs(o) * widest > limit_px:  # beyond the reference's window: the footprint energy
            v = torch.where(step.abs() > limit_px, 0.0, v)  # counts that loss, so fall back
        out.add_(v, alpha=wk)
    return out[:, None]


def shade(frame: Frame, p: SeparableSSSParams) -> torch.Tensor:
    known = {f.name for f in dataclasses.fields(SSSParams)}
    sp = make_params(EFFECT, {k: v for k, v in frame.effect_params.items() if k in known})
    offsets, weights = kernel(p.taps, p.spacing, sp.energy)
    b, h, w = frame.shape
    M = frame.mask.float()  # (B, 1, H, W)
    L = frame["L"] * M
    Ps = frame["Ps"] * M
    Ds = Ps[:, 2:3]
    # d = Rscatt / s(A) per channel; its size on screen is d * f / Ds (f: focal length, px).
    d = (frame["Rscatt"] * M / float(burley.scale(p.albedo))).clamp_min(0)  # (B, 3, H, W)
    inv_z = torch.where(M > 0, 1 / Ds.clamp_min(1e-6), 0.0)
    fx = frame.K[:, 0, 0].view(b, 1, 1, 1)
    fy = frame.K[:, 1, 1].view(b, 1, 1, 1)

    # Colour channels become batch rows: each gets its own kernel width.
    def rows(t: torch.Tensor) -> torch.Tensor:
        return t.reshape(b * 3, 1, h, w)

    def rep(t: torch.Tensor) -> torch.Tensor:
        return t.expand(b, 3, h, w).reshape(b * 3, 1, h, w)

    D, Mr = rep(Ds), rep(M)
    dr = rows(d)[:, 0]
    C = rows(L)
    for axis, f in ((0, fx), (1, fy)):
        d_px = rows(d * f * inv_z)[:, 0]
        C = _pass(C, D, Mr, dr, d_px, axis, p, offsets, weights, float(sp.max_radius) + 0.5)
    out = C.reshape(b, 3, h, w)
    if p.footprint:
        axes = footprint(Ps, M, frame.K)  # (B, 2, H, W)
        axes = axes[:, None].expand(b, 3, 2, h, w).reshape(b * 3, 2, h, w)
        out = out * footprint_energy(axes, dr, sp.max_radius).reshape(b, 3, h, w)
    return (out * M).float()


SPEC = BaselineSpec(
    name="separable-sss",
    effect="sss",
    citation="Jimenez, Zsolnai, Jarabo, Freude, Auzinger, Wu, von der Pahlen, Wimmer, Gutierrez: "
    "Separable Subsurface Scattering. Computer Graphics Forum 34(6), 2015",
    description="two 1-D blurs of L with the projected Christensen-Burley profile per colour "
    "channel, width d f / Ds, follow-surface depth test, scaled by the reference's kernel sum "
    "for the pixel footprint; one albedo assumed for d",
    params=SeparableSSSParams,
    shade=shade,
    reads=("Ps", "Rscatt", "L", "mask"),
    presets={"jimenez": {"taps": 25, "footprint": False}, "fast": {"taps": 9}},
    ladder=tuple({"taps": n} for n in (5, 9, 13, 17, 25, 33, 41)),
)
