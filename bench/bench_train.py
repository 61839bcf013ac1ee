"""Training throughput at 256x256 on this machine's CPU, for ao and dof: the loader alone
(samples/s decoded and batched from the shards) against full training steps (samples/s), and the
forward pass of each effect's network at 768x512 (the paper's Table 1 timing resolution)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch
from bench_ao import SCENE, header
from torch.utils.data import DataLoader

from dsgen import backend
from dsgen.effects import EFFECTS
from dsgen.loader import Layout, ShardDataset
from dsgen.model import DeepShader, parameter_count
from dsgen.plan import RenderConfig
from dsgen.train import TrainConfig, train

BATCH = 8


def loader_rate(ds: Path, workers: int, batches: int = 20) -> float:
    loader = DataLoader(ShardDataset(ds, "train"), batch_size=BATCH, num_workers=workers)
    it = iter(loader)
    next(it)
    t = time.perf_counter()
    for _ in range(batches):
        next(it)
    return batches * BATCH / (time.perf_counter() - t)


def main() -> None:
    from dsgen.render.run import render_dataset

    backend.variant()
    header("dsgen training benchmark")
    print(f"# torch {torch.__version__}, {torch.get_num_threads()} threads, batch {BATCH}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        print("\n## 1. loader vs training, 256x256 (samples/s; mono effects: one per channel)")
        for effect in ("ao", "dof"):
            cfg = RenderConfig(
                effect=effect,
                scenes=(SCENE,),
                views=8,
                test_views=0,
                val_fraction=0.0,
                res=256,
                spp=16,
                shard_size=4,
            )
            render_dataset(cfg, tmp / effect, show_progress=False)
            loader0, loader2 = loader_rate(tmp / effect, 0), loader_rate(tmp / effect, 2)
            run = TrainConfig(
                data=str(tmp / effect),
                out=str(tmp / f"run-{effect}"),
                steps=30,
                batch_size=BATCH,
                val_every=10**6,
                checkpoint_every=10**6,
            )
            rate = train(run, show_progress=False)["samples_per_s"]
            bound = "loader" if loader0 < rate else "training steps"
            print(
                f"{effect:<4} loader {loader0:7.1f} (0 workers) {loader2:7.1f} (2 workers)   "
                f"training {rate:6.1f}   -> bound by {bound} (in-process loading)"
            )
    print("\n## 2. forward pass at 768x512, batch 1 (mono: three channels as a batch of 3)")
    for name, spec in EFFECTS.items():
        io = Layout.of(spec)
        net = DeepShader(io.in_channels, io.out_channels, spec.u0, spec.levels, spec.kernel).eval()
        x = torch.randn(3 if spec.mono else 1, io.in_channels, 512, 768)
        with torch.no_grad():
            net(x)
            t = time.perf_counter()
            for _ in range(3):
                net(x)
        ms = (time.perf_counter() - t) / 3 * 1e3
        print(f"{name:<6} {parameter_count(net):>8,} parameters  {ms:8.1f} ms (CPU)")


if __name__ == "__main__":
    main()
