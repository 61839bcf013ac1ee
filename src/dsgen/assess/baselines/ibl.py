"""Prefiltered image-based lighting: the environment map convolved once with the diffuse cosine
lobe and with Phong lobes of a ladder of glossiness exponents, then read per pixel at the normal
and at the mirror direction (the classic split of IBL into irradiance and glossy maps; the
diffuse part is the irradiance environment map of Ramamoorthi and Hanrahan 2001, here by direct
convolution rather than 9 spherical-harmonic coefficients).

With M_n(r) = (n + 1) / 2 pi * integral of Le(w) max(0, w.r)^n dw (the map's mean under the
normalised lobe around r), the reference's integral of Le f cos is approximated by

    Rdiff * M_1(Nw) + Rspec * M_n(R) * max(0, Nw.Cw),      R = 2 (Nw.Cw) Nw - Cw.

The diffuse term is exact (M_1 = E / pi, E the irradiance). The specular term needs the
integral of Le against the weight (n + 2) / 2 pi max(0, w.R)^n max(0, w.N) (the Phong lobe
times the cosine at the light direction, clipped at the horizon as in the reference). That
weight is replaced by a normalised Phong lobe of the same total, centre of weight D and spread
(moments computed per pixel in closed form over the azimuth): its total is (n + 2) / (n + 1) g,
g the lobe's mean clipped cosine; its exponent m follows from the mean cosine to D, which is
(m + 1) / (m + 2) for a cos^m lobe. So

    spec = Rspec * (n + 2) / (n + 1) * g * M_m(D),

exact for a constant map; what it ignores is the weight's shape beyond those moments. Without
the fit (`fit_lobe=False`), the common split M_n(R) * mean cosine under-estimates broad lobes
lit by small bright lights by up to 40 % on the studio map. M between the ladder's exponents is
interpolated linearly in log n.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.assess.baselines.environment import load, phong_exponents
from dsgen.effects.ibl import IBLParams


@dataclass(frozen=True)
class PrefilteredIBLParams:
    levels: int = 6
    """Glossiness levels: exponents spaced evenly in log n from 1 to n_max (1 is the diffuse)."""
    n_max: float = 256.0
    """Sharpest prefiltered lobe; glossier surfaces are read from it (the data's Rgloss <= 256)."""
    resolution: int = 128
    """Most rows of a prefiltered map (each lobe gets about 4 pixels per lobe width, at most
    this many; the diffuse map is 32 rows)."""

    fit_lobe: bool = True
    """Read the glossy maps with a lobe fitted to the Phong lobe times the clipped cosine (its
    centre of weight and spread); off: the Phong lobe itself at the mirror direction."""

    def __post_init__(self):
        if self.levels < 2 or not self.n_max > 1:
            raise ValueError(f"need levels >= 2 and n_max > 1, got {self.levels}, {self.n_max}")
        if self.resolution < 8:
            raise ValueError(f"resolution must be >= 8 rows, got {self.resolution}")


def clipped_cosine(
    n: torch.Tensor, c: torch.Tensor, nodes: int = 24
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Moments of max(0, w.N) over w from the normalised lobe (n + 1) / 2 pi max(0, w.R)^n, R
    at cos(angle) c from N (n, c: (B, 1, ...)): its mean g, and the means of w.R and of w.T times
    it (T the unit vector towards N perpendicular to R), which point to the lobe's centre of
    weight. Over the angle to R, s = cos^(n+1) makes the lobe uniform in s (midpoint rule);
    over the azimuth phi the means of max(0, a + b cos phi) and cos phi times it are closed form.
    """
    sin_a = (1 - c * c).clamp_min(0).sqrt()
    g, along_r, along_t = (torch.zeros_like(c) for _ in range(3))
    for k in range(nodes):
        cos_t = ((k + 0.5) / nodes) ** (1 / (n + 1))
        sin_t = (1 - cos_t * cos_t).clamp_min(0).sqrt()
        a, b = cos_t * c, sin_t * sin_a  # w.N = a + b cos(phi)
        full, none = a >= b, a <= -b
        phi0 = torch.acos((-a / b.clamp_min(1e-12)).clamp(-1.0, 1.0))  # where w.N = 0
        part = (a * phi0 + b * torch.sin(phi0)) / torch.pi
        mean = torch.where(full, a, torch.where(none, 0.0, part))
        part_c = (a * torch.sin(phi0) + b * (phi0 / 2 + torch.sin(2 * phi0) / 4)) / torch.pi
        mean_cos = torch.where(full, b / 2, torch.where(none, 0.0, part_c))
        g = g + mean
        along_r = along_r + cos_t * mean
        along_t = along_t + sin_t * mean_cos
    return g / nodes, along_r / nodes, along_t / nodes


def shade(frame: Frame, p: PrefilteredIBLParams) -> torch.Tensor:
    """(B, 3, H, W) unshadowed Phong IBL of the frame's surfaces; 0 on background."""
    envmap = frame.effect_params.get("envmap", IBLParams.envmap)
    env = load(IBLParams(envmap).envmap, frame.device)
    exponents = phong_exponents(p.levels, p.n_max)
    Nw, Cw = frame["Nw"], frame["Cw"]  # (B, 3, H, W) world space, unit
    cos_o = (Nw * Cw).sum(1, keepdim=True)
    N = torch.where(cos_o < 0, -Nw, Nw)  # as the renderer: the normal faces the viewer
    cos_o = cos_o.abs()
    R = 2 * cos_o * N - Cw  # mirror direction of the view about the normal
    diffuse = env.lobe(N, torch.ones_like(cos_o), exponents[:1], p.resolution)
    n = frame["Rgloss"].clamp_min(0)
    g, along_r, along_t = clipped_cosine(n, cos_o)
    if p.fit_lobe:
        # Centre of weight of lobe * clipped cosine, bent from R towards N, and its spread.
        T = N - cos_o * R
        T = T / T.norm(dim=1, keepdim=True).clamp_min(1e-12)
        D = along_r * R + along_t * T
        rho = (D.norm(dim=1, keepdim=True) / g.clamp_min(1e-12)).clamp(0.5, 1 - 1e-6)
        m = (2 * rho - 1) / (1 - rho)
    else:
        D, m = R, n
    glossy = env.lobe(D, m, exponents, p.resolution) * ((n + 2) / (n + 1))
    out = frame["Rdiff"] * diffuse + frame["Rspec"] * glossy * g
    return out * frame.mask


SPEC = BaselineSpec(
    name="prefiltered-ibl",
    effect="ibl",
    citation="Ramamoorthi and Hanrahan 2001; Kautz et al. 2000 (prefiltered environment maps)",
    description="environment map prefiltered by cosine and Phong lobes, read at N and at the "
    "mirror direction",
    params=PrefilteredIBLParams,
    shade=shade,
    reads=("Nw", "Cw", "Rdiff", "Rspec", "Rgloss", "mask"),
    ladder=(
        {"levels": 2, "resolution": 32},
        {"levels": 3, "resolution": 48},
        {"levels": 4, "resolution": 64},
        {"levels": 5, "resolution": 96},
        {"levels": 6, "resolution": 128},
        {"levels": 8, "resolution": 192},
        {"levels": 10, "resolution": 256},
    ),
)
