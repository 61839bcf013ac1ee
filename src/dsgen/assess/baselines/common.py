"""Screen-space building blocks shared by the baselines: pixel grids, projection, buffer fetches
and per-pixel noise, as pure torch functions of (B, C, H, W) tensors."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F


def pixel_centres(h: int, w: int, device=None) -> torch.Tensor:
    """(1, 2, H, W) pixel-centre coordinates (x = col + 1/2, y = row + 1/2)."""
    y, x = torch.meshgrid(
        torch.arange(h, device=device, dtype=torch.float32) + 0.5,
        torch.arange(w, device=device, dtype=torch.float32) + 0.5,
        indexing="ij",
    )
    return torch.stack([x, y])[None]


def project(P: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Pixel coordinates (B, 2, ...) of camera-space points P (B, 3, ...) under K (B, 3, 3)."""
    shape = (K.shape[0],) + (1,) * (P.dim() - 2)
    fx, fy = K[:, 0, 0].view(shape), K[:, 1, 1].view(shape)
    cx, cy = K[:, 0, 2].view(shape), K[:, 1, 2].view(shape)
    z = P[:, 2].clamp_min(1e-6)
    return torch.stack([fx * P[:, 0] / z + cx, fy * P[:, 1] / z + cy], 1)


def unproject(xy: torch.Tensor, depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Camera-space points (B, 3, ...) at pixel coordinates xy (B, 2, ...) and depth (B, ...)."""
    shape = (K.shape[0],) + (1,) * (xy.dim() - 2)
    fx, fy = K[:, 0, 0].view(shape), K[:, 1, 1].view(shape)
    cx, cy = K[:, 0, 2].view(shape), K[:, 1, 2].view(shape)
    return torch.stack([(xy[:, 0] - cx) / fx * depth, (xy[:, 1] - cy) / fy * depth, depth], 1)


def inside(xy: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """(B, ...) bool: pixel coordinates xy (B, 2, ...) fall inside the image."""
    return (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)


def fetch(buf: torch.Tensor, xy: torch.Tensor, mode: str = "nearest") -> torch.Tensor:
    """buf (B, C, H, W) at pixel coordinates xy (B, 2, h, w): (B, C, h, w); 'nearest' reads the
    pixel containing xy, 'bilinear' interpolates between centres; outside, the nearest border."""
    h, w = buf.shape[-2:]
    grid = torch.stack([xy[:, 0] * (2 / w) - 1, xy[:, 1] * (2 / h) - 1], -1)
    return F.grid_sample(buf, grid, mode=mode, padding_mode="border", align_corners=False)


def interleaved_noise(h: int, w: int, device=None) -> torch.Tensor:
    """(1, 1, H, W) in [0, 1): Jimenez's interleaved gradient noise, the per-pixel jitter that
    a real-time shader rotates its sample pattern with (then blurs away or accumulates)."""
    xy = pixel_centres(h, w, device) - 0.5
    t = 0.06711056 * xy[:, 0] + 0.00583715 * xy[:, 1]
    return torch.frac(52.9829189 * torch.frac(t))[:, None]


def camera_to_world(v: torch.Tensor, to_world: torch.Tensor) -> torch.Tensor:
    """World-space directions (B, 3, ...) of camera-space directions v (B, 3, ...)."""
    R = to_world[:, :3, :3]
    return torch.einsum("bij,bj...->bi...", R, v)


def golden_angle(i: int) -> float:
    """The i-th angle of the golden-angle sequence, radians: well spread for any count."""
    return (i * math.pi * (3 - math.sqrt(5))) % (2 * math.pi)


def depth_aware_blur(
    ao: torch.Tensor,
    Ps: torch.Tensor,
    Ns: torch.Tensor | None,
    mask: torch.Tensor,
    radius: int,
    depth_tolerance: float = 0.01,
    normal_power: float = 8.0,
) -> torch.Tensor:
    """(B, C, H, W) ao denoised by a separable cross-bilateral blur (horizontal, then vertical),
    the pass a real-time AO shader runs over its noisy per-pixel-rotated estimate. Ps (B, 3, H, W)
    camera-space positions, Ns (B, 3, H, W) unit normals or None, mask (B, 1, H, W) bool.

    A tap at offset k weighs exp(-k^2 / 2 sigma^2), sigma = (radius + 1) / 2, times a Gaussian in
    its point's distance from the centre's tangent plane (without Ns: its depth difference) over
    depth_tolerance times the centre's depth, times max(Ns.Nq, 0)^normal_power. The tangent plane
    keeps a slanted plane's taps at full weight, where a plain depth difference would grow along
    it; the normal term keeps the two faces of a crease apart. Taps on background or outside the
    image weigh 0. The result is the centre plus the weighted mean of the taps' differences from
    it, so that a constant image stays exactly constant; pixels off the mask are unchanged."""
    if radius < 0 or not depth_tolerance > 0 or normal_power < 0:
        raise ValueError(
            f"blur: radius and normal_power must be >= 0 and depth_tolerance > 0, "
            f"got {radius}, {normal_power}, {depth_tolerance}"
        )
    if radius == 0:
        return ao
    c = ao.shape[1]
    two_sigma2 = 2 * ((radius + 1) / 2) ** 2
    crease = Ns is not None and normal_power > 0
    if Ns is None:  # the plane of constant depth
        Ns = torch.zeros_like(Ps)
        Ns[:, 2] = 1
    # tap Q's scaled distance from the centre's plane: Q . plane - offset
    plane = Ns / (depth_tolerance * Ps[:, 2:3].clamp_min(1e-6))  # (B, 3, H, W)
    offset = (plane * Ps).sum(1, keepdim=True)  # (B, 1, H, W)
    geometry = [Ps, mask.to(ao.dtype)] + ([Ns] if crease else [])
    out = ao
    for dim in (-1, -2):
        n = ao.shape[dim]
        pad = (radius, radius, 0, 0) if dim == -1 else (0, 0, radius, radius)
        # zero padding: a tap beyond the border reads mask 0 and so weighs nothing
        G = F.pad(torch.cat([out, *geometry], 1), pad)  # (B, C + 4 [+ 3], H', W')
        acc = torch.zeros_like(out)
        total = torch.ones_like(offset)  # the centre's own weight
        for k in range(-radius, radius + 1):
            if k == 0:
                continue
            T = G.narrow(dim, radius + k, n)
            gap = (plane * T[:, c : c + 3]).sum(1, keepdim=True) - offset
            w = T[:, c + 3 : c + 4] * torch.exp(-(k * k) / two_sigma2 - gap * gap)
            if crease:
                w = w * (Ns * T[:, c + 4 :]).sum(1, keepdim=True).clamp_min(0) ** normal_power
            acc += w * (T[:, :c] - out)
            total += w
        out = torch.where(mask, out + acc / total, out)
    return out
