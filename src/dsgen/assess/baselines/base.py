"""What every classic screen-space shader declares, and the frame of buffers it shades.

A baseline is pure torch on stored buffers, device-agnostic and vectorised: it reads the effect's
network inputs (plus the view's intrinsics and pose from the sample json) and returns an image
shaped like the effect's reference. Knobs are a frozen dataclass; the paper's settings are named
presets; `ladder` lists settings of rising cost, from which `--same-time` picks one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from dsgen.storage.manifest import Manifest


@dataclass
class Frame:
    """A batch of samples as a screen-space shader sees them, all tensors on one device."""

    buffers: dict[str, torch.Tensor]
    """(B, C, H, W) float32 per schema name, `mask` included."""
    K: torch.Tensor
    """(B, 3, 3) pinhole intrinsics (OpenCV: x right, y down, z forward)."""
    to_world: torch.Tensor
    """(B, 4, 4) camera-to-world of each view, OpenCV camera axes."""
    effect_params: dict = field(default_factory=dict)
    """The data set's effect parameters (dataset.json config.params): AO radius, envmap, ..."""
    views: list[dict] = field(default_factory=list)
    """Per sample, what the effect drew for the view (sample json 'effect_view')."""

    def __getitem__(self, name: str) -> torch.Tensor:
        if name not in self.buffers:
            raise ValueError(f"this data set stores no {name!r}; has {', '.join(self.buffers)}")
        return self.buffers[name]

    @property
    def mask(self) -> torch.Tensor:
        """(B, 1, H, W) bool: True where a surface was hit."""
        return self.buffers["mask"] > 0.5

    @property
    def device(self) -> torch.device:
        return self.buffers["mask"].device

    @property
    def shape(self) -> tuple[int, int, int]:
        """(B, H, W)."""
        b, _, h, w = self.buffers["mask"].shape
        return b, h, w

    @staticmethod
    def of(
        samples: list[tuple[dict[str, np.ndarray], dict]],
        effect_params: dict,
        device: torch.device | str = "cpu",
    ) -> Frame:
        """A frame from decoded samples: [(arrays (H, W, C) per buffer, sample json)]."""
        names = samples[0][0].keys()
        buffers = {
            n: torch.from_numpy(np.stack([a[n] for a, _ in samples]).transpose(0, 3, 1, 2))
            .contiguous()
            .to(device)
            for n in names
        }
        cams = [m["camera"] for _, m in samples]
        K = torch.tensor(np.array([c["K"] for c in cams]), dtype=torch.float32, device=device)
        pose = torch.tensor(
            np.array([c["to_world"] for c in cams]), dtype=torch.float32, device=device
        )
        views = [m.get("effect_view", {}) for _, m in samples]
        return Frame(buffers, K, pose, dict(effect_params), views)


@dataclass(frozen=True)
class BaselineSpec:
    """One classic screen-space shader for one effect."""

    name: str
    effect: str
    """The effect whose reference it approximates."""
    citation: str
    description: str
    params: type
    """Frozen dataclass of the method's knobs, each with a default."""
    shade: Callable[[Frame, Any], torch.Tensor]
    """(frame, params) -> (B, C_ref, H, W) float32, shaped and scaled like the reference."""
    reads: tuple[str, ...]
    """Buffers it reads: a subset of the effect's network inputs and `mask`."""
    presets: dict[str, dict] = field(default_factory=dict)
    """Named settings, e.g. the paper's same-time setting."""
    ladder: tuple[dict, ...] = ()
    """Settings of rising cost; `--same-time` picks the dearest one within the network's time."""
    data_defaults: Callable[[Manifest], dict] = lambda meta: {}
    """Settings that follow from a data set's manifest (dataset.json), under presets and values."""
