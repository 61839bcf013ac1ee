"""The Deep Shading network (paper Sec. 4.2): a U-shaped CNN of grouped convolutions.

Level n has u0 * 2^n kernels in 2^n convolution groups. Every step is one k x k convolution and a
leaky ReLU. Down: one step per level, 2x2 mean pooling between levels. The coarsest level is a
single step. Up: bilinear upsampling of the coarser output, concatenated with the down output of
the same level, one step; the up step of level 0 writes the output channels. A one-level network
is a down step followed by the output step. Parameter counts reproduce Table 1.

Inputs are first conditioned per channel, x' = (x - shift) / scale, with shift and scale kept as
buffers of the network (identity unless the trainer sets them from the data set's statistics),
so a checkpoint, `shade` and the ONNX graph all carry them and deployment stays one call.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

SLOPE = 0.01
"""Leaky ReLU slope for negative values (Maas et al.)."""
INITS = ("he", "torch")


def check_shape(u0: int, levels: int, kernel: int) -> None:
    """The network shapes that exist: levels and u0 >= 1, an odd kernel, an even u0 for the
    2^n convolution groups (checked before any weight is allocated)."""
    if levels < 1 or u0 < 1 or kernel < 1 or kernel % 2 == 0:
        raise ValueError(
            f"need levels >= 1, u0 >= 1 and an odd kernel, got {levels}, {u0}, {kernel}"
        )
    if levels > 1 and u0 % 2:
        raise ValueError(f"u0 must be even for 2^n convolution groups, got {u0}")


class Step(nn.Module):
    """One convolution and its leaky ReLU; 'same' padding keeps the resolution."""

    def __init__(self, cin: int, cout: int, kernel: int, groups: int):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, kernel, padding=kernel // 2, groups=groups)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.leaky_relu(self.conv(x), SLOPE)


class DeepShader(nn.Module):
    """(B, C_in, H, W) -> (B, C_out, H, W); any H, W (padded inside to a multiple of 2^(L-1))."""

    in_shift: torch.Tensor
    in_scale: torch.Tensor

    def __init__(self, cin: int, cout: int, u0: int, levels: int, kernel: int, init: str = "he"):
        super().__init__()
        if init not in INITS:
            raise ValueError(f"--init must be one of {', '.join(INITS)}, got {init!r}")
        check_shape(u0, levels, kernel)
        self.levels = levels
        self.register_buffer("in_shift", torch.zeros(cin))
        self.register_buffer("in_scale", torch.ones(cin))
        width = [u0 * 2**n for n in range(levels)]
        self.down = nn.ModuleList(
            Step(cin if n == 0 else width[n - 1], width[n], kernel, 2**n) for n in range(levels)
        )
        self.up = nn.ModuleList(
            Step(3 * width[n], width[n], kernel, 2**n) for n in range(1, levels - 1)
        )
        top = width[0] + (width[1] if levels > 1 else 0)
        self.out = Step(top, cout, kernel, 1)
        if init == "he":
            self.apply(_he)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        x = (x - self.in_shift[:, None, None]) / self.in_scale[:, None, None]
        m = 2 ** (self.levels - 1)
        pad_h, pad_w = (-h) % m, (-w) % m
        # Traced for ONNX, the padding is always in the graph (its amounts follow the input's
        # size); eagerly, a size that needs none costs no copy.
        if torch.jit.is_tracing() or pad_h or pad_w:
            x = F.pad(x, (0, pad_w, 0, pad_h), mode="replicate")
        skips = []
        for n, step in enumerate(self.down):
            x = step(x if n == 0 else F.avg_pool2d(x, 2))  # (B, u0 2^n, H / 2^n, W / 2^n)
            skips.append(x)
        for n in range(self.levels - 2, -1, -1):
            x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
            x = torch.cat([x, skips[n]], dim=1)
            x = self.out(x) if n == 0 else self.up[n - 1](x)
        if self.levels == 1:
            x = self.out(x)
        return x[..., :h, :w]


def _he(m: nn.Module) -> None:
    """He et al.'s fan-in init for leaky ReLUs, per group: each step keeps its input's variance.
    PyTorch's default (a = sqrt(5)) shrinks it ~6x a step, so the 11 steps through the coarse
    levels start silent and learn last: the long-range part of the shading."""
    if isinstance(m, nn.Conv2d):
        nn.init.kaiming_normal_(m.weight, a=SLOPE, nonlinearity="leaky_relu")
        assert m.bias is not None  # every Step's convolution has one
        nn.init.zeros_(m.bias)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
