"""An environment map for the screen-space baselines, in torch: bilinear lookup by world direction
with the renderer's convention, and maps prefiltered by normalised Phong lobes (for IBL and DO).

Convention of `dsgen.render.environment.Environment.eval`: u = atan2(d.x, -d.z) / 2 pi mod 1,
v = acos(d.y) / pi, row 0 looking up (+Y); bilinear between pixel centres, wrapping in u and
clamping in v.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import OpenEXR
import torch
import torch.nn.functional as F

from dsgen.scene import envmaps


def read_map(path: Path) -> np.ndarray:
    """(H, W, 3) float32 linear RGB lat-long map from an RGB .exr (as `envmaps.write_exr`)."""
    if path.suffix.lower() != ".exr":
        raise ValueError(
            f"environment map '{path}': only .exr maps are supported by the baselines "
            "(convert .hdr to .exr)"
        )
    channels = OpenEXR.File(str(path), separate_channels=True).channels()
    if not all(c in channels for c in "RGB"):
        raise ValueError(f"environment map '{path}' has no R, G, B channels")
    image = np.stack([channels[c].pixels for c in "RGB"], -1).astype(np.float32)
    if image.ndim != 3 or image.shape[1] < 2 or not np.all(np.isfinite(image)):
        raise ValueError(f"environment map '{path}' must be a finite RGB lat-long image")
    return image


def directions(h: int, w: int, device=None) -> torch.Tensor:
    """(3, h, w) unit world directions of a lat-long map's pixel centres."""
    theta = (torch.arange(h, device=device, dtype=torch.float32) + 0.5) * (math.pi / h)
    phi = (torch.arange(w, device=device, dtype=torch.float32) + 0.5) * (2 * math.pi / w)
    t, p = torch.meshgrid(theta, phi, indexing="ij")
    return torch.stack([torch.sin(p) * torch.sin(t), torch.cos(t), -torch.cos(p) * torch.sin(t)])


def solid_angles(h: int, w: int, device=None) -> torch.Tensor:
    """(h, 1) solid angle of one pixel of each row of an (h, w) lat-long map (sums to 4 pi)."""
    edges = torch.arange(h + 1, device=device, dtype=torch.float64) * (math.pi / h)
    band = torch.cos(edges[:-1]) - torch.cos(edges[1:])
    return (band * (2 * math.pi / w)).float()[:, None]


def lookup(image: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
    """Bilinear radiance (B, C, ...) of a (C, H, W) lat-long map in world directions d (B, 3, ...),
    exactly as the renderer's `Environment.eval` (wraps in u, clamps in v)."""
    c, h, w = image.shape
    d = d / d.norm(dim=1, keepdim=True).clamp_min(1e-12)
    u = torch.atan2(d[:, 0], -d[:, 2]) * (0.5 / math.pi)
    u = u - torch.floor(u)
    v = torch.acos(d[:, 1].clamp(-1.0, 1.0)) * (1 / math.pi)
    x = u * w - 0.5
    y = (v * h - 0.5).clamp(0.0, h - 1.0)
    x0, y0 = torch.floor(x), torch.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    j0 = torch.remainder(x0.long(), w)
    j1 = torch.remainder(j0 + 1, w)
    i0 = y0.long()
    i1 = (i0 + 1).clamp_max(h - 1)
    flat = image.reshape(c, h * w)

    def px(i: torch.Tensor, j: torch.Tensor) -> torch.Tensor:
        out = flat[:, (i * w + j).reshape(-1)].reshape(c, *i.shape)  # (C, B, ...)
        return out.movedim(0, 1)

    top = px(i0, j0) * (1 - fx) + px(i0, j1) * fx
    bottom = px(i1, j0) * (1 - fx) + px(i1, j1) * fx
    return top * (1 - fy) + bottom * fy


def downsample(image: torch.Tensor, h: int) -> torch.Tensor:
    """(C, h, 2h) area average of a (C, H, W) lat-long map, each pixel weighted by its solid
    angle so that the map's integral over the sphere is kept; unchanged when already small."""
    if image.shape[1] <= h:
        return image
    weight = solid_angles(image.shape[1], image.shape[2], image.device).expand(-1, image.shape[2])
    num = F.adaptive_avg_pool2d((image * weight)[None], (h, 2 * h))[0]
    den = F.adaptive_avg_pool2d(weight[None, None], (h, 2 * h))[0]
    return num / den


def lobe_height(n: float, cap: int) -> int:
    """Rows of a map prefiltered by a cos^n lobe: about four pixels per lobe width
    1/sqrt(n + 1), at least 32, at most `cap`."""
    return int(min(cap, max(32, math.ceil(4 * math.pi * math.sqrt(n + 1)))))


def phong_filter(image: torch.Tensor, n: float, height: int) -> torch.Tensor:
    """(C, height, 2 height) map M_n(r) = (n + 1) / 2 pi * integral of Le(w) max(0, w.r)^n dw of
    a (C, H, W) lat-long map: its mean under the normalised Phong lobe around each direction r.

    The map is first area-averaged to `height` rows. Between one output row and one source row
    the lobe weight depends only on the difference in longitude, so each pair is a circular
    convolution along the row, done by FFT: exact quadrature on the downsampled map at the cost
    of height^2 short FFT products. Normalised by the discrete lobe's own integral, so that a
    constant map stays exactly constant.
    """
    src = downsample(image, height)
    c, h, w = src.shape
    dev = src.device
    theta = (torch.arange(h, device=dev, dtype=torch.float32) + 0.5) * (math.pi / h)
    dphi = torch.arange(w, device=dev, dtype=torch.float32) * (2 * math.pi / w)
    sin, cos = torch.sin(theta), torch.cos(theta)
    # (h_out, h_src, w): cosine between an output pixel and a source pixel dphi further on
    cosine = torch.addcmul(
        (cos[:, None] * cos[None, :])[..., None],
        (sin[:, None] * sin[None, :])[..., None],
        torch.cos(dphi)[None, None],
    )
    lobe = torch.exp(n * torch.log(cosine.clamp_min(1e-30))) * (cosine > 0)
    lobe = lobe * solid_angles(h, w, dev).view(1, h, 1)
    total = lobe.sum((1, 2))  # (h_out,): the discrete lobe's integral per output row
    # The lobe is even in dphi, so its spectrum is real: one real batched product per frequency.
    kernel = torch.fft.rfft(lobe, dim=-1).real.permute(2, 0, 1).contiguous()  # (freq, out, src)
    spectrum = torch.fft.rfft(src, dim=-1).permute(2, 1, 0)  # (freq, h_src, C)
    re, im = (kernel @ x.contiguous() for x in (spectrum.real, spectrum.imag))
    out = torch.complex(re, im).permute(2, 1, 0)
    out = torch.fft.irfft(out, n=w, dim=-1)  # (C, h, w): circular convolution along rows
    return (out / total.clamp_min(1e-30)[None, :, None]).contiguous()


class EnvironmentMap:
    """A lat-long map on one device, with a cache of its Phong-prefiltered versions."""

    def __init__(self, image: torch.Tensor):
        self.image = image
        """(3, H, W) float32 linear radiance."""
        self._filtered: dict[tuple[float, int], torch.Tensor] = {}

    def eval(self, d: torch.Tensor) -> torch.Tensor:
        """(B, 3, ...) radiance arriving from world directions d (B, 3, ...)."""
        return lookup(self.image, d)

    def filtered(self, n: float, cap: int = 256) -> torch.Tensor:
        """(3, h, 2h) the map through the normalised cos^n lobe (`phong_filter`), cached."""
        key = (float(n), lobe_height(n, cap))
        if key not in self._filtered:
            self._filtered[key] = phong_filter(self.image, key[0], key[1])
        return self._filtered[key]

    def lobe(self, d: torch.Tensor, n: torch.Tensor, exponents: tuple[float, ...], cap: int = 256):
        """(B, 3, ...) mean radiance under the normalised cos^n lobe around world directions d
        (B, 3, ...), n (B, 1, ...) per pixel: lookups in maps prefiltered at `exponents`
        (increasing, > 0), interpolated linearly in log n; n is clamped to their range."""
        logs = [math.log(e) for e in exponents]
        t = torch.log(n.clamp(exponents[0], exponents[-1]))
        out = torch.zeros_like(d)
        for k, tk in enumerate(logs):
            # hat weight of level k in log n: 1 at its exponent, 0 at its neighbours'
            w = torch.ones_like(t)
            if k > 0:
                w = torch.where(t < tk, (t - logs[k - 1]) / (tk - logs[k - 1]), w)
            if k + 1 < len(logs):
                w = torch.where(t > tk, (logs[k + 1] - t) / (logs[k + 1] - tk), w)
            w = w.clamp(0.0, 1.0)
            out = out + w * lookup(self.filtered(exponents[k], cap), d)
        return out


@lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int, device: str) -> EnvironmentMap:
    image = torch.from_numpy(read_map(Path(path))).permute(2, 0, 1).contiguous()
    return EnvironmentMap(image.to(device))


def load(name: str, device: torch.device | str = "cpu") -> EnvironmentMap:
    """The environment map `name` (built-in name or .exr path, `envmaps.resolve`) on `device`;
    one object per (file, device), so its prefiltered maps are computed once."""
    path = envmaps.resolve(name)
    return _load(str(path.resolve()), path.stat().st_mtime_ns, str(torch.device(device)))


def phong_exponents(levels: int, n_max: float) -> tuple[float, ...]:
    """`levels` glossiness exponents spaced evenly in log n from 1 to n_max."""
    if levels < 2 or not n_max > 1:
        raise ValueError(f"need levels >= 2 and n_max > 1, got {levels} and {n_max}")
    return tuple(float(n_max ** (k / (levels - 1))) for k in range(levels))
