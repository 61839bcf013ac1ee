"""What determines an ingested data set's bytes, light to import (the command line builds its
options from it): IngestConfig and the capture's pinhole Intrinsics."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in OpenCV's convention (pixel centres at integer coordinates)."""

    fx: float
    fy: float
    cx: float
    cy: float

    def K(self) -> np.ndarray:
        """dsgen's K: K @ Ps / Ps.z = (col + 0.5, row + 0.5, 1)."""
        import numpy as np  # here: the command line imports this module

        return np.array([[self.fx, 0, self.cx + 0.5], [0, self.fy, self.cy + 0.5], [0, 0, 1.0]])

    @staticmethod
    def parse(text: str) -> Intrinsics:
        try:
            fx, fy, cx, cy = (float(v) for v in text.split(","))
        except ValueError:
            raise ValueError(f"--intrinsics {text!r}: expected fx,fy,cx,cy in pixels") from None
        return Intrinsics.checked(fx, fy, cx, cy, f"--intrinsics {text!r}")

    @staticmethod
    def checked(fx: float, fy: float, cx: float, cy: float, where: str) -> Intrinsics:
        """Intrinsics with finite values and positive focal lengths (a negative one mirrors
        the image), else one line naming `where`."""
        if not all(math.isfinite(v) for v in (fx, fy, cx, cy)):
            raise ValueError(f"{where}: fx, fy, cx, cy must be finite, got {fx}, {fy}, {cx}, {cy}")
        if not (fx > 0 and fy > 0):
            raise ValueError(f"{where}: focal lengths must be > 0 pixels, got fx {fx}, fy {fy}")
        return Intrinsics(fx, fy, cx, cy)


@dataclass(frozen=True)
class IngestConfig:
    """Everything that determines an ingested data set's bytes; saved in its ingest.json."""

    src: str
    """The capture: one sequence or a folder of sequences."""
    intrinsics: str | None = None
    """fx,fy,cx,cy in pixels (OpenCV) (default: intrinsics.json in the sequence or SRC)."""
    depth_scale: float | None = None
    """16-bit PNG depth units per metre (default: intrinsics.json's depth_scale, else 5000, as
    TUM writes; many sensors write 1000)."""
    disparity: bool = False
    """Depth files hold disparities d in pixels: depth = fx * baseline / (d + doffs)."""
    stereo_baseline: float | None = None
    """Stereo baseline, metres (with disparity)."""
    doffs: float = 0.0
    """Disparity offset of the two principal points, pixels (Middlebury's doffs)."""
    min_depth: float = 0.1
    """Nearer depths are masked, metres."""
    max_depth: float = 20.0
    """Farther depths are masked, metres."""
    edge: float = 0.05
    """A depth step to a neighbour of more than this share of the depth is a discontinuity."""
    normal_window: float = 0.05
    """Ns: the largest plane-fit window, metres across at the pixel's depth (so the same patch
    at any resolution); smaller windows where a larger one would span an edge or a crease."""
    normal_smoothing: float = 0.08
    """Ns: where the depth is noisier than its quantisation, normals are averaged over this
    many metres among neighbours of like normal and depth (0: never)."""
    crop: int | None = None
    """Centre square crop of this size, pixels (before --res)."""
    res: int | None = None
    """Resize to res x res after the crop (depth by nearest neighbour: never mixed across
    edges); needs a square image."""
    split_by: str = "sequence"
    """sequence: whole sequences go to train, val or test; frame: frames are split."""
    test: tuple[str, ...] = ()
    """Sequences for test (split_by sequence); with split_by frame, the last test_fraction."""
    val_fraction: float = 0.1
    """Share of the (non-test) sequences, or of each sequence's frames, kept for val."""
    test_fraction: float = 0.0
    """With split_by frame: the share of each sequence's last frames kept for test."""
    shard_size: int = 100
    """Frames per shard."""
    seed: int = 0
    """Recorded in the samples (ingest draws no random numbers)."""

    def checked(self) -> IngestConfig:
        if self.split_by not in ("sequence", "frame"):
            raise ValueError(f"--split-by must be sequence or frame, got {self.split_by!r}")
        if self.disparity and not (self.stereo_baseline and self.stereo_baseline > 0):
            raise ValueError("--disparity needs --stereo-baseline, metres, > 0")
        if not 0 < self.min_depth < self.max_depth < math.inf:
            raise ValueError(
                f"--min-depth and --max-depth must be 0 < min < max, got "
                f"{self.min_depth}, {self.max_depth}"
            )
        if self.depth_scale is not None and not 0 < self.depth_scale < math.inf:
            raise ValueError(f"--depth-scale must be finite and > 0, got {self.depth_scale}")
        if not 0 < self.edge < math.inf:
            raise ValueError(
                f"--edge must be a share of the depth > 0, got {self.edge} (0.05: a 5 % step)"
            )
        if not 0 < self.normal_window < math.inf:
            raise ValueError(f"--normal-window must be > 0 metres, got {self.normal_window}")
        if not 0 <= self.normal_smoothing < math.inf:
            raise ValueError(
                f"--normal-smoothing must be >= 0 metres (0: none), got {self.normal_smoothing}"
            )
        if not math.isfinite(self.doffs):
            raise ValueError(f"--doffs must be finite, got {self.doffs}")
        for name, v in (
            ("--val-fraction", self.val_fraction),
            ("--test-fraction", self.test_fraction),
        ):
            if not 0 <= v < 1:
                raise ValueError(f"{name} must be in [0, 1), got {v}")
        for name, px in (("--crop", self.crop), ("--res", self.res)):
            if px is not None and px < 8:
                raise ValueError(f"{name} must be >= 8 pixels, got {px}")
        if self.shard_size < 1:
            raise ValueError(f"--shard-size must be >= 1, got {self.shard_size}")
        if self.intrinsics:
            Intrinsics.parse(self.intrinsics)
        return self
