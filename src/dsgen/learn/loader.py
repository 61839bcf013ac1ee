"""Training examples straight from the shards: a torch IterableDataset (no renderer imports).

Shards are split across data-loader workers and distributed ranks; EXRs are decoded in the
workers; samples pass a small shuffle buffer; online augmentation applies `augment.transform`,
which gives exactly the arrays a baked augmented shard holds. Mono effects (Table 1) yield each
colour channel as its own example: the colour inputs' matching channel with the non-colour ones.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from dsgen import augment
from dsgen.effects import EffectSpec, get_effect
from dsgen.effects.base import Layout
from dsgen.sample import decode, nonfinite
from dsgen.schema import ATTRIBUTES, SPLITS
from dsgen.storage import manifest
from dsgen.storage.shards import read_samples


def examples(layout: Layout, arrays: dict[str, np.ndarray], ref: np.ndarray):
    """[(x (C_in, H, W), y (C_out, H, W))] float32 tensors of one sample under `layout`."""
    channels = range(ref.shape[-1]) if layout.mono else [None]
    out = []
    for c in channels:
        parts = [
            arrays[n][..., c : c + 1] if c is not None and ATTRIBUTES[n].colour else arrays[n]
            for n in layout.inputs
        ]
        y = ref[..., c : c + 1] if c is not None else ref
        x = np.concatenate(parts, -1)
        # copies: the tensors never share memory with (possibly cached, read-only) buffers
        out.append(
            (
                torch.from_numpy(np.array(x.transpose(2, 0, 1), order="C")),
                torch.from_numpy(np.array(y.transpose(2, 0, 1), order="C")),
            )
        )
    return out


def input_statistics(
    ds: Path, samples: int = 64, meta: manifest.Manifest | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per network input channel (C_in,), the mean and standard deviation over surface pixels of
    the first `samples` train samples (in shard order): the conditioning `train` stores in the
    network. Colour channels (L, Ldiff, Rdiff, ...) keep the identity: they are already in the
    output's units, and a few lights seen directly (L ~ 1e5) would set their deviation to ~25
    and hide the image from the network. Constant channels get scale 1."""
    data = ShardDataset(ds, "train", loop=False, shuffle=0, meta=meta)
    sums: torch.Tensor | float = 0.0
    squares: torch.Tensor | float = 0.0
    count = 0
    for n, (_, arrays, ref, _) in enumerate(data.samples()):
        if n >= samples:
            break
        surface = torch.from_numpy(arrays["mask"][..., 0] > 0)
        for x, _ in examples(data.layout, arrays, ref):
            x = x[:, surface].double()  # (C_in, surface pixels)
            sums, squares, count = sums + x.sum(1), squares + (x * x).sum(1), count + x.shape[1]
    if not count:
        raise ValueError(f"'{ds}' has no surface pixels in its train split")
    assert isinstance(sums, torch.Tensor) and isinstance(squares, torch.Tensor)  # count > 0
    mean = sums / count
    std = (squares / count - mean * mean).clamp_min(0).sqrt()
    std = torch.where(std > 1e-6, std, torch.ones_like(std))
    colour = torch.tensor(data.layout.colour_channels())
    return torch.where(colour, 0.0, mean).float(), torch.where(colour, 1.0, std).float()


def random_crop(
    arrays: dict[str, np.ndarray], ref: np.ndarray, size: int, rng: np.random.Generator
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The same random size x size window of a sample's (H, W, C) buffers and reference. Cut
    before the dihedral transform, which then works on a quarter of the pixels (128 of 256): a
    window of a transformed image is a transformed window, per-pixel vector maps do not care."""
    h, w = ref.shape[:2]
    if size >= min(h, w):
        return arrays, ref
    i, j = int(rng.integers(h - size + 1)), int(rng.integers(w - size + 1))
    window = (slice(i, i + size), slice(j, j + size))
    return {k: a[window] for k, a in arrays.items()}, ref[window]


def _finite(shard: str, key: str, arrays: dict, ref: np.ndarray, meta: dict) -> tuple:
    """A decoded sample, refused if it holds NaN/Inf: one would turn every weight into NaN."""
    bad = nonfinite({**arrays, "reference": ref})
    if bad:
        raise ValueError(
            f"{shard}: sample {key!r} has NaN/Inf values in {', '.join(bad)}; run `dsgen verify`"
        )
    return key, arrays, ref, meta


def online_transforms(spec: EffectSpec) -> tuple[str, ...]:
    """Transforms drawn on the fly: the paper's six, rotations only for baked environments."""
    return augment.PAPER_SIX[:4] if spec.bakes_environment else augment.PAPER_SIX


def _rank() -> tuple[int, int]:
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1))


# Purposes of a stream's random numbers, so that no two draw the same numbers.
_ORDER, _DRAWS = 1, 2


class ShardDataset(IterableDataset):
    """Examples of one split of a data set, forever (`loop`) or once, shuffled by `seed`; a
    training run's stream starts again at checkpoint step `start` as its resume does."""

    def __init__(
        self,
        ds: Path,
        split: str,
        online_augment: bool = False,
        seed: int = 0,
        loop: bool = True,
        shuffle: int = 32,
        crop: int = 0,
        cache_mb: int = 0,
        meta: manifest.Manifest | None = None,
        start: int = 0,
    ):
        self.ds = Path(ds)
        if split not in SPLITS:
            raise ValueError(f"--split must be train, val or test, got {split!r}")
        meta = meta or manifest.read(self.ds)  # the caller's copy, when it has one
        self.spec = get_effect(meta.effect)
        self.layout = self.spec.layout
        self.shards = meta.split_shards(split)
        if not self.shards:
            raise ValueError(f"'{ds}' has no {split} samples")
        manifest.check_shards(self.ds, meta, (split,))
        self.transforms = online_transforms(self.spec) if online_augment else ("id",)
        self.seed, self.start, self.loop, self.shuffle, self.crop = seed, start, loop, shuffle, crop
        self.cache_bytes, self._cached_bytes = cache_mb << 20, 0
        self._cache: dict[int, list] = {}

    def samples(self, epoch: int = 0):
        """Decoded (key, arrays, reference, meta) of this worker's share of one pass.

        Every worker and rank draws the same shard order for an epoch, then takes its own
        shards (or, with fewer shards than parts, its own samples), so parts never overlap.
        """
        info = get_worker_info()
        worker, workers = (info.id, info.num_workers) if info else (0, 1)
        rank, world = _rank()
        part, parts = rank * workers + worker, world * workers
        order = np.arange(len(self.shards))
        if self.shuffle:
            key = [self.seed, self.start, _ORDER, epoch]
            order = np.random.default_rng(key).permutation(order)
        by_shard = len(order) >= parts
        index = 0
        for i in order[part::parts] if by_shard else order:
            for key, *sample in self._shard(i):
                if by_shard or index % parts == part:
                    yield (key, *sample)
                index += 1

    def _shard(self, i: int) -> Iterable:
        """A shard's decoded samples, kept in memory (read-only) while they fit `cache_mb`: an
        epoch after the first decodes nothing (EXR decoding is half a CPU step's time)."""
        if i in self._cache:
            return self._cache[i]
        decoded = (
            _finite(self.shards[i], key, *decode(members, f"{self.shards[i]}: sample {key!r}"))
            for key, members in read_samples(self.ds / self.shards[i])
        )
        if self._cached_bytes >= self.cache_bytes:
            return decoded
        kept = list(decoded)
        size = 0
        for _, arrays, ref, _ in kept:
            for a in (*arrays.values(), ref):
                a.setflags(write=False)
                size += a.nbytes
        if self._cached_bytes + size <= self.cache_bytes:
            self._cache[i] = kept
            self._cached_bytes += size
        return kept

    def __iter__(self):
        info = get_worker_info()
        rng = np.random.default_rng(
            [self.seed, self.start, _DRAWS, info.id if info else 0, _rank()[0]]
        )
        buffer, epoch = [], 0
        while True:
            for _, arrays, ref, meta in self.samples(epoch):
                if self.crop:
                    arrays, ref = random_crop(arrays, ref, self.crop, rng)
                name = self.transforms[rng.integers(len(self.transforms))]
                if name != "id":
                    both, _ = augment.transform({**arrays, self.layout.reference: ref}, meta, name)
                    ref = both.pop(self.layout.reference)
                    arrays = both
                for example in examples(self.layout, arrays, ref):
                    buffer.append(example)
                    if len(buffer) >= max(1, self.shuffle):
                        yield buffer.pop(rng.integers(len(buffer)))
            epoch += 1
            if not self.loop:
                break
        while buffer:
            yield buffer.pop(rng.integers(len(buffer)))
