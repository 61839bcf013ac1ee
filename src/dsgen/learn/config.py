"""What determines a training run, light to import (the command line builds its options from
it): TrainConfig, its choices, and how a resumed run takes its settings."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

from dsgen.storage import manifest

if TYPE_CHECKING:
    import torch

Loss = Literal["dssim", "l1", "l2", "dssim+l1", "dssim+l2"]
Init = Literal["he", "torch"]
Optimiser = Literal["adam", "adadelta", "sgd"]
Augment = Literal["auto", "none", "online"]
Normalise = Literal["none", "stats"]
Schedule = Literal["constant", "cosine"]
Precision = Literal["auto", "fp32", "bf16", "fp16"]
Device = Literal["auto", "cpu", "cuda"]
"""The choices of TrainConfig's fields (the command line lists and completes them)."""
OPTIMISERS = get_args(Optimiser)
LEARNING_RATES = {"adam": 3e-3, "adadelta": 1.0, "sgd": 1e-2}
"""Default learning rates: Adam's measured best for these networks; ADADELTA needs none (1)."""
NORMALISE = get_args(Normalise)
SCHEDULES = get_args(Schedule)
PRECISIONS = get_args(Precision)
SSIM_WINDOW = 8
"""Side of the DSSIM loss's patches (`losses.ssim`): the smallest crop it can score."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything that determines a training run; saved as `config.json` in the run folder."""

    data: str
    """The data set folder."""
    out: str
    """The run folder: config, checkpoints, logs."""
    steps: int = 1000
    """Optimiser steps."""
    batch_size: int = 8
    """Examples per step."""
    loss: Loss = "dssim"
    """dssim (paper), l1, l2, dssim+l1 or dssim+l2 (Sec. 6.3)."""
    u0: int | None = None
    """Kernels on level 0 (default: the effect's Table 1 value)."""
    levels: int | None = None
    """Levels (default: Table 1)."""
    kernel: int | None = None
    """Kernel size (default: Table 1)."""
    init: Init = "he"
    """Weights: he (fan-in for leaky ReLUs, keeps every level alive) or torch (PyTorch's)."""
    optimiser: Optimiser = "adam"
    """adam (measured best), adadelta (the paper's: decay 0.9) or sgd (momentum 0.9)."""
    lr: float | None = None
    """Learning rate (default: adam 0.003, adadelta 1, sgd 0.01)."""
    seed: int = 0
    """Seed of weights and sample order."""
    checkpoint_every: int = 200
    """Steps between checkpoints."""
    val_every: int = 200
    """Steps between validation losses."""
    val_batches: int = 4
    """Batches of the val split per validation loss."""
    loader_workers: int = 0
    """Data-loader worker processes (0: decode in the training process)."""
    augment: Augment = "auto"
    """online (a random dihedral transform per sample, as 'dsgen augment' bakes), none, or auto:
    online unless the data set is augmented already."""
    device: Device = "auto"
    """auto (cuda if available, else cpu), cpu or cuda."""
    normalise: Normalise = "stats"
    """stats: inputs conditioned per channel by the train split's mean and deviation (kept in
    the network, so shade and ONNX apply them); none: raw buffers as the paper feeds them."""
    crop: int = 128
    """Train on random square crops of this size (0: whole images, as the paper)."""
    schedule: Schedule = "cosine"
    """Learning rate: cosine decay to 0 over --steps, or constant."""
    cache_mb: int = 4096
    """Decoded training samples kept in memory, MiB per loader process (0: decode every epoch)."""
    threads: int = 0
    """CPU threads (0: one per core that other processes leave free, chosen again as their load
    changes; a set count stays, also in a resumed run, which then trains the floats of an
    uninterrupted one)."""
    precision: Precision = "auto"
    """Autocast of the forward pass: auto (fp16 with loss scaling on CUDA, bf16 on CPUs with
    AVX-512 BF16 / AMX, else fp32), fp32, bf16 (those CPUs, and GPUs) or fp16 (CUDA only)."""

    def resolved(self, meta: manifest.Manifest | None = None) -> TrainConfig:
        """This config with the effect's defaults filled in and every value checked against
        the data set (`meta`: its manifest, read here when not given)."""
        from dsgen.effects import get_effect  # here: the command line imports this module
        from dsgen.learn.losses import get_loss
        from dsgen.learn.model import check_shape

        meta = meta or manifest.read(Path(self.data))
        spec = get_effect(meta.effect)
        if self.steps < 1 or self.batch_size < 1:
            raise ValueError(
                f"--steps and --batch-size must be >= 1, got {self.steps}, {self.batch_size}"
            )
        get_loss(self.loss)
        if self.optimiser not in OPTIMISERS:
            raise ValueError(
                f"unknown optimiser {self.optimiser!r}; known: {', '.join(OPTIMISERS)}"
            )
        for name, value, known in (
            ("--normalise", self.normalise, NORMALISE),
            ("--schedule", self.schedule, SCHEDULES),
            ("--precision", self.precision, PRECISIONS),
            ("--init", self.init, get_args(Init)),
        ):
            if value not in known:
                raise ValueError(f"{name} must be one of {', '.join(known)}, got {value!r}")
        device = pick_device(self.device)  # a device this machine lacks: one clear error
        if self.precision == "fp16" and device.type != "cuda":
            raise ValueError("--precision fp16 needs a CUDA device; on CPU use bf16 or fp32")
        if self.cache_mb < 0:
            raise ValueError(f"--cache-mb must be >= 0, got {self.cache_mb}")
        if self.crop < 0 or 0 < self.crop < SSIM_WINDOW:
            raise ValueError(
                f"--crop must be >= 0 pixels and 0 or >= {SSIM_WINDOW} (the DSSIM window), "
                f"got {self.crop}"
            )
        if self.augment not in ("auto", "none", "online"):
            raise ValueError(f"--augment must be auto, none or online, got {self.augment!r}")
        baked = meta.augmentation
        if spec.captured and self.augment == "online":
            raise ValueError(
                f"--augment online: '{self.data}' is captured ({spec.name}), its light fixed in "
                "camera space; a rotated or flipped image would move it (use --augment none)"
            )
        if baked and self.augment == "online":
            raise ValueError(
                f"--augment online: '{self.data}' is augmented already "
                f"({', '.join(baked.transforms)}); use --augment none"
            )
        if self.lr is not None and not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"--lr must be a finite number > 0, got {self.lr}")
        for name, count, low in (
            ("--checkpoint-every", self.checkpoint_every, 1),
            ("--val-every", self.val_every, 1),
            ("--val-batches", self.val_batches, 1),
            ("--loader-workers", self.loader_workers, 0),
            ("--threads", self.threads, 0),
            ("--u0", self.u0, 1),
            ("--levels", self.levels, 1),
            ("--kernel", self.kernel, 1),
        ):
            if count is not None and count < low:
                raise ValueError(f"{name} must be >= {low}, got {count}")
        u0 = spec.u0 if self.u0 is None else self.u0
        levels = spec.levels if self.levels is None else self.levels
        kernel = spec.kernel if self.kernel is None else self.kernel
        shape = dataclasses.replace(self, u0=u0, levels=levels, kernel=kernel)
        size = min(meta.resolution)  # images are padded to a multiple of 2^(levels - 1)
        if 2 ** (levels - 1) > 4 * size:
            raise ValueError(
                f"--levels {levels}: the images ({size} px) would be padded to "
                f"{2 ** (levels - 1)} px; expected at most {(4 * size).bit_length()} levels"
            )
        check_shape(u0, levels, kernel)
        return dataclasses.replace(
            shape,
            data=str(Path(self.data).resolve()),
            lr=self.lr or LEARNING_RATES[self.optimiser],
            augment=("none" if baked or spec.captured else "online")
            if self.augment == "auto"
            else self.augment,
        )


CONTINUATION = (
    "data",
    "out",
    "steps",
    "checkpoint_every",
    "val_every",
    "val_batches",
    "loader_workers",
    "device",
    "cache_mb",
    "precision",
    "threads",
)
"""Settings a resumed run takes from its new call; the rest is its recipe, kept from the run."""
LEGACY = {"normalise": "none", "crop": 0, "schedule": "constant", "init": "torch"}
"""What a config.json from before a setting existed meant by leaving it out."""


RENAMED = {"workers": "loader_workers"}
"""Settings an older config.json names differently."""


def pick_device(name: str) -> torch.device:
    """The torch device of --device; one clear error for a device this machine lacks."""
    import torch  # here: the command line imports this module

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in ("cpu", "cuda") and not name.startswith("cuda:"):
        raise ValueError(f"--device must be auto, cpu or cuda, got {name!r}")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {name}: this machine has no CUDA device; use cpu or auto")
    return torch.device(name)
