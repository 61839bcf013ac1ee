"""Losses of the paper (Sec. 4.2, 6.3): DSSIM over 8 x 8 patches per channel, and L1 / L2."""

from __future__ import annotations

import torch
import torch.nn.functional as F

C1, C2 = 0.01**2, 0.03**2
"""SSIM stabilisers for a data range of 1 (linear radiance and AO)."""


def ssim(
    x: torch.Tensor, y: torch.Tensor, window: int = 8, stride: int | None = None
) -> torch.Tensor:
    """Mean SSIM of (B, C, H, W) images over `window` x `window` patches, per channel, one value
    per image (B,). stride = window (default) tiles the image as the paper does; stride 1 slides.
    Statistics are uniform over a patch, variances and covariance population ones."""
    stride = stride or window
    mean = lambda t: F.avg_pool2d(t, window, stride)  # noqa: E731
    mx, my = mean(x), mean(y)
    vx = mean(x * x) - mx * mx
    vy = mean(y * y) - my * my
    cov = mean(x * y) - mx * my
    s = ((2 * mx * my + C1) * (2 * cov + C2)) / ((mx * mx + my * my + C1) * (vx + vy + C2))
    return s.flatten(1).mean(1)


def dssim(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(1 - SSIM) / 2 per image (B,), in [0, 1]."""
    return (1 - ssim(x, y)) / 2


LOSSES = {
    "dssim": lambda x, y: dssim(x, y).mean(),
    "l1": lambda x, y: (x - y).abs().mean(),
    "l2": lambda x, y: ((x - y) ** 2).mean(),
    "dssim+l1": lambda x, y: dssim(x, y).mean() + (x - y).abs().mean(),
    "dssim+l2": lambda x, y: dssim(x, y).mean() + ((x - y) ** 2).mean(),
}


def get_loss(name: str):
    if name not in LOSSES:
        raise ValueError(f"unknown loss {name!r}; known: {', '.join(LOSSES)}")
    return LOSSES[name]
