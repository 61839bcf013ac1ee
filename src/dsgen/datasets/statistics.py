"""A data set's statistics: per split and channel min, mean, max, percentiles and NaN/Inf counts."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dsgen.datasets.checks import iter_samples
from dsgen.progress import Bar
from dsgen.sample import decode as decode_sample
from dsgen.sample import decode_stderr
from dsgen.schema import STDERR
from dsgen.storage import manifest


class ChannelStats:
    """Running min, mean, max and NaN/Inf count of one EXR channel, and a random pick of its
    values for percentiles."""

    def __init__(self):
        self.min, self.max, self.sum, self.n, self.nonfinite = np.inf, -np.inf, 0.0, 0, 0
        self.picked: list[np.ndarray] = []

    def add(self, values: np.ndarray, every: np.ndarray, pixels: int, rng) -> None:
        """`values`: the channel where it counts (surface pixels); `every`: all its pixels."""
        self.nonfinite += int((~np.isfinite(every)).sum())
        v = values[np.isfinite(values)]
        if v.size == 0:
            return
        self.min, self.max = min(self.min, float(v.min())), max(self.max, float(v.max()))
        self.sum += float(v.sum(dtype=np.float64))
        self.n += v.size
        self.picked.append(rng.choice(v, min(pixels, v.size), replace=False))

    def summary(self) -> dict:
        picked = np.concatenate(self.picked) if self.picked else np.full(1, np.nan)
        p1, p50, p99 = np.percentile(picked, [1, 50, 99])
        nan = float("nan")
        return {
            "min": self.min if self.n else nan,
            "mean": self.sum / self.n if self.n else nan,
            "max": self.max if self.n else nan,
            "p1": float(p1),
            "p50": float(p50),
            "p99": float(p99),
            "nonfinite": self.nonfinite,
        }


def stats(ds: Path, pixels: int = 4096, show_progress: bool = True) -> dict:
    """Per split, per EXR channel: min, mean, max and 1/50/99 % percentiles over the finite
    values of surface pixels (the reference over all pixels), and the count of NaN/Inf values
    over all pixels; percentiles from `pixels` random pixels per sample."""
    ds = Path(ds)
    meta = manifest.read(ds)
    manifest.check_shards(ds, meta)
    attrs, ref = meta.buffers()
    rng = np.random.default_rng(0)
    acc: dict[str, dict[str, ChannelStats]] = {}
    with Bar("stats", sum(meta.samples.values()), "samples", show=show_progress) as bar:
        for shard, key, members in iter_samples(ds, meta.shards):
            bar.advance()
            arrays, reference, info = decode_sample(members, f"{shard}: sample {key!r}")
            split = acc.setdefault(shard.split("/")[0], {})
            mask = arrays["mask"][..., 0] > 0
            stderr = decode_stderr(members, info)
            if stderr is not None:
                arrays[STDERR[ref.name].name] = stderr
            for b in [*attrs, ref, *([STDERR[ref.name]] if stderr is not None else [])]:
                a = reference if b is ref else arrays[b.name]
                values = a.reshape(-1, b.channels) if b is ref else a[mask]
                for c, channel in enumerate(b.exr_channels):
                    split.setdefault(channel, ChannelStats()).add(
                        values[:, c], a[..., c], pixels, rng
                    )
    return {
        split: {channel: s.summary() for channel, s in channels.items()}
        for split, channels in acc.items()
    }
