"""FXAA 3.11, the quality path (Lottes 2011): find pixels on a luma edge, search along the edge
for its two ends, and blend each pixel with its neighbour across the edge by how far it sits
from the nearer end (the edge's coverage of the pixel, if the edge were a straight line between
the ends), or by the sub-pixel aliasing estimate where that is larger.

Vectorised: every pixel runs the same steps on whole-image tensors; the end search is a loop over
the preset's steps in which pixels that found both ends stop moving. Luma is sqrt of the linear
Rec. 601 luma, FXAA's gamma-2 approximation of perceptual luma (the data is linear radiance, so
the final blend is done on linear colour, like the box-filtered reference). Reads L only: FXAA
works on the image alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.assess.baselines.common import fetch, pixel_centres

PRESETS: dict[int, tuple[float, ...]] = {
    10: (1.5, 3.0, 12.0),
    11: (1.0, 1.5, 3.0, 12.0),
    12: (1.0, 1.5, 2.0, 4.0, 12.0),
    13: (1.0, 1.5, 2.0, 2.0, 4.0, 12.0),
    14: (1.0, 1.5, 2.0, 2.0, 2.0, 4.0, 12.0),
    15: (1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 4.0, 12.0),
    20: (1.5, 2.0, 8.0),
    21: (1.0, 1.5, 2.0, 8.0),
    22: (1.0, 1.5, 2.0, 2.0, 8.0),
    23: (1.0, 1.5, 2.0, 2.0, 2.0, 8.0),
    24: (1.0, 1.5, 2.0, 2.0, 2.0, 3.0, 8.0),
    25: (1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0),
    26: (1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0),
    27: (1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0),
    28: (1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0),
    29: (1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0),
    39: (1.0, 1.0, 1.0, 1.0, 1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0),
}
"""FXAA 3.11's quality presets: the step lengths (pixels) of the end-of-edge search. 1x: more
dither, 2x: less, 39: none; the last step is a guess that the edge goes on, never fetched."""
RGB_LUMA = (0.299, 0.587, 0.114)
"""Rec. 601 luma weights, as FXAA's integration notes compute luma."""


@dataclass(frozen=True)
class FXAAParams:
    preset: int = 12
    """Quality preset (FXAA_QUALITY__PRESET): sets the end-of-edge search steps; 12 is FXAA's
    default, 39 the most thorough."""
    edge_threshold: float = 0.166
    """Least local contrast, relative to the brightest luma of the cross, to filter a pixel
    (FXAA: 0.333 too little, 0.25 low quality, 0.166 default, 0.125 high, 0.063 overkill)."""
    edge_threshold_min: float = 0.0833
    """Least local contrast in absolute luma, so darks are left alone (FXAA: 0.0833 default,
    0.0625 high quality, 0.0312 visible limit)."""
    subpix: float = 0.75
    """Amount of sub-pixel aliasing removal (FXAA: 1 softer, 0.75 default, 0.5 sharper, 0 off)."""

    def __post_init__(self):
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {self.preset}")
        if not 0 <= self.edge_threshold <= 1:
            raise ValueError(f"edge_threshold must be in [0, 1], got {self.edge_threshold}")
        if self.edge_threshold_min < 0:
            raise ValueError(f"edge_threshold_min must be >= 0, got {self.edge_threshold_min}")
        if not 0 <= self.subpix <= 1:
            raise ValueError(f"subpix must be in [0, 1], got {self.subpix}")


def luma(L: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) FXAA luma of linear colour L (B, 3, H, W): sqrt of Rec. 601 luma."""
    w = torch.tensor(RGB_LUMA, device=L.device, dtype=L.dtype).view(1, 3, 1, 1)
    return (L * w).sum(1, keepdim=True).clamp_min(0).sqrt()


def _neighbours(x: torch.Tensor) -> dict[str, torch.Tensor]:
    """The 3 x 3 neighbourhood of every pixel of x (B, C, H, W), edges clamped like a texture
    fetch: N is the row above (y - 1), W the column to the left."""
    h, w = x.shape[-2:]
    p = F.pad(x, (1, 1, 1, 1), mode="replicate")
    at = lambda dy, dx: p[..., 1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]  # noqa: E731
    return {
        "N": at(-1, 0), "S": at(1, 0), "W": at(0, -1), "E": at(0, 1),
        "NW": at(-1, -1), "NE": at(-1, 1), "SW": at(1, -1), "SE": at(1, 1),
    }  # fmt: skip


def fxaa(L: torch.Tensor, p: FXAAParams) -> torch.Tensor:
    """(B, 3, H, W) FXAA of linear colour L (B, 3, H, W); pixels that exit early are L itself."""
    b, _, h, w = L.shape
    Y = luma(L)
    lM = Y
    n = _neighbours(Y)
    lN, lS, lW, lE = n["N"], n["S"], n["W"], n["E"]

    # ---- local contrast early exit (on the cross) ----
    hi = torch.maximum(torch.maximum(torch.maximum(lN, lS), torch.maximum(lW, lE)), lM)
    lo = torch.minimum(torch.minimum(torch.minimum(lN, lS), torch.minimum(lW, lE)), lM)
    contrast = hi - lo
    active = contrast >= torch.clamp_min(hi * p.edge_threshold, p.edge_threshold_min)

    # ---- edge direction from the 3 x 3 second differences ----
    lNW, lNE, lSW, lSE = n["NW"], n["NE"], n["SW"], n["SE"]
    edge_horz = (
        (lNW + lSW - 2 * lW).abs() + 2 * (lN + lS - 2 * lM).abs() + (lNE + lSE - 2 * lE).abs()
    )
    edge_vert = (
        (lNW + lNE - 2 * lN).abs() + 2 * (lW + lE - 2 * lM).abs() + (lSW + lSE - 2 * lS).abs()
    )
    horz = edge_horz >= edge_vert  # the edge runs along x: blend across it in y, search in x

    # ---- sub-pixel aliasing: the pixel against its 3 x 3 low-pass ----
    lowpass = (2 * (lN + lS + lW + lE) + (lNW + lNE + lSW + lSE)) / 12
    c = ((lowpass - lM).abs() / contrast.clamp_min(1e-12)).clamp(0, 1)
    subpix = ((3 - 2 * c) * c * c).square() * p.subpix

    # ---- the side of the edge: the neighbour across it with the larger gradient ----
    l1 = torch.where(horz, lN, lW)  # the negative side (up or left)
    l2 = torch.where(horz, lS, lE)
    g1, g2 = (l1 - lM).abs(), (l2 - lM).abs()
    side_neg = g1 >= g2
    gradient = torch.maximum(g1, g2)
    sign = torch.where(side_neg, -1.0, 1.0)  # towards the pixel across the edge
    pair_mean = torch.where(side_neg, l1 + lM, l2 + lM) / 2
    threshold = gradient / 4
    m_below = (lM - pair_mean) < 0

    # ---- end-of-edge search, both ways, on the line between the pixel and its pair ----
    xy = pixel_centres(h, w, L.device).expand(b, -1, -1, -1)
    along = torch.cat([horz, ~horz], 1).float()  # (B, 2, H, W) unit step along the edge
    across = torch.cat([~horz, horz], 1).float() * sign * 0.5
    base = xy + across
    steps = PRESETS[p.preset]
    pos_n = base - along * steps[0]
    pos_p = base + along * steps[0]
    end_n = fetch(Y, pos_n, "bilinear") - pair_mean
    end_p = fetch(Y, pos_p, "bilinear") - pair_mean
    done_n = end_n.abs() >= threshold
    done_p = end_p.abs() >= threshold
    for i, step in enumerate(steps[1:], start=1):
        pos_n = torch.where(done_n, pos_n, pos_n - along * step)
        pos_p = torch.where(done_p, pos_p, pos_p + along * step)
        if i == len(steps) - 1:
            break  # the last step is not fetched: the edge is taken to go on
        if bool((done_n & done_p | ~active).all()):
            break
        end_n = torch.where(done_n, end_n, fetch(Y, pos_n, "bilinear") - pair_mean)
        end_p = torch.where(done_p, end_p, fetch(Y, pos_p, "bilinear") - pair_mean)
        done_n = done_n | (end_n.abs() >= threshold)
        done_p = done_p | (end_p.abs() >= threshold)

    # ---- blend by the distance to the nearer end ----
    dist_n = ((xy - pos_n) * along).sum(1, keepdim=True)
    dist_p = ((pos_p - xy) * along).sum(1, keepdim=True)
    nearer_n = dist_n < dist_p
    dist = torch.minimum(dist_n, dist_p)
    # At the nearer end the luma must have crossed to the other side of the pair's mean.
    good = torch.where(nearer_n, (end_n < 0) != m_below, (end_p < 0) != m_below)
    offset = torch.where(good, 0.5 - dist / (dist_n + dist_p), 0.0)
    offset = torch.maximum(offset, subpix)

    # The bilinear fetch at the offset position is a lerp towards the pixel across the edge.
    nb = _neighbours(L)
    other = torch.where(
        horz, torch.where(side_neg, nb["N"], nb["S"]), torch.where(side_neg, nb["W"], nb["E"])
    )
    blended = L + offset * (other - L)
    return torch.where(active, blended, L)


def shade(frame: Frame, p: FXAAParams) -> torch.Tensor:
    return fxaa(frame["L"], p).float()


SPEC = BaselineSpec(
    name="fxaa",
    effect="aa",
    citation="Lottes: FXAA. NVIDIA white paper, 2011 (FXAA 3.11, quality path)",
    description="luma edges found by local contrast, end-of-edge search along them, blend "
    "across the edge by the coverage that implies, plus sub-pixel aliasing removal",
    params=FXAAParams,
    shade=shade,
    reads=("L",),
    presets={
        "default": {"preset": 12},
        "high": {"preset": 29, "edge_threshold": 0.125, "edge_threshold_min": 0.0625},
        "extreme": {"preset": 39, "edge_threshold": 0.063, "edge_threshold_min": 0.0312},
    },
    ladder=tuple({"preset": q} for q in (10, 12, 13, 15, 26, 28, 39)),
)
