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
