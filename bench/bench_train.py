"""Training throughput on this machine's CPU, side by side in one run: (1) one AO training step
(forward, DSSIM, backward, Adam) at 256x256 and on 128x128 crops, memory layouts and precisions
against the contiguous fp32 step dsgen used before; (2) the loader, decoding every epoch against
the in-memory cache; (3) `dsgen train` end to end, its defaults against no cache; (4) each
effect's network at 768x512 (Table 1's timing size), one pass per reference channel."""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from bench_ao import SCENE, header

from dsgen import backend
from dsgen.assess.timing import network_ms
from dsgen.effects import EFFECTS
from dsgen.learn.loader import ShardDataset
from dsgen.learn.losses import dssim
from dsgen.learn.model import DeepShader, parameter_count
from dsgen.learn.train import TrainConfig, train
from dsgen.pipeline.plan import RenderConfig

BATCH = 8


def bf16_supported() -> bool:
    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


AO_NET, DOF_NET = (6, 8, 6), (3, 16, 5)
"""Input channels, u0 and levels of AO's network and of dof's (the u0-16 effects')."""


def unet_step(
    res: int,
    layout: str = "channels_last",
    precision: str = "fp32",
    net_shape: tuple[int, int, int] = AO_NET,
) -> Callable[[], None]:
    """One training step of a mono network (batch BATCH, random inputs at res x res, DSSIM, Adam)
    as a function to call; AO's network unless net_shape says otherwise."""
    torch.manual_seed(0)
    cin, u0, levels = net_shape
    net = DeepShader(cin, 1, u0, levels, 3)
    x, y = torch.randn(BATCH, cin, res, res), torch.rand(BATCH, 1, res, res)
    if layout != "contiguous":
        net = net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        x = x.contiguous(memory_format=torch.channels_last)
    f = torch.compile(net) if layout == "channels_last+compile" else net
    opt = torch.optim.Adam(net.parameters(), 1e-3)

    def step():
        with torch.autocast("cpu", torch.bfloat16, enabled=precision == "bf16"):
            pred = f(x)
        loss = dssim(pred.float(), y).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    return step


def step_rate(res: int, layout: str, precision: str, steps: int = 6) -> float:
    """Samples/s of AO training steps on random inputs at res x res."""
    step = unet_step(res, layout, precision)
    for _ in range(2):
        step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return steps * BATCH / (time.perf_counter() - t)


def loader_ms(ds: Path, cache_mb: int, crop: int) -> float:
    """Milliseconds per example after one full epoch (the cache filled), online augmentation."""
    data = ShardDataset(ds, "train", online_augment=True, crop=crop, cache_mb=cache_mb)
    n = sum(1 for _ in data.samples())
    it = iter(data)
    for _ in range(n + 8):
        next(it)
    t = time.perf_counter()
    for _ in range(2 * n):
        next(it)
    return (time.perf_counter() - t) / (2 * n) * 1e3


def main() -> None:
    from dsgen.pipeline.run import render_dataset

    backend.variant()
    header("dsgen training benchmark")
    print(f"# torch {torch.__version__}, {torch.get_num_threads()} threads, batch {BATCH}")

    print("\n## 1. one AO training step (samples/s; ratio to the contiguous fp32 step)")
    variants = [
        ("contiguous", "fp32"),
        ("channels_last", "fp32"),
        ("channels_last+compile", "fp32"),
    ]
    if bf16_supported():
        variants.append(("channels_last", "bf16"))
    for res in (256, 128):
        rates = {v: step_rate(res, *v) for v in variants}
        base = rates[variants[0]]
        for (layout, precision), r in rates.items():
            print(f"{res:>3}x{res:<3} {layout:<22} {precision:<5} {r:7.1f}   {r / base:5.2f}x")
    if not bf16_supported():
        print("(bf16: this CPU has no AVX-512 BF16 / AMX, not measured)")

    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        cfg = RenderConfig(
            effect="ao",
            scenes=(SCENE,),
            views=24,
            test_views=0,
            val_fraction=0.0,
            res=256,
            spp=8,
            shard_size=8,
        )
        render_dataset(cfg, tmp / "ao", show_progress=False)
        print("\n## 2. loader, ms per example after one epoch (online augmentation)")
        for crop in (0, 128):
            plain, cached = loader_ms(tmp / "ao", 0, crop), loader_ms(tmp / "ao", 4096, crop)
            print(
                f"crop {crop:>3}: decode every epoch {plain:6.2f}   cached {cached:6.2f}   "
                f"{plain / cached:5.2f}x"
            )
        print("\n## 3. dsgen train end to end, AO (samples/s over 60 steps; ratio to defaults)")
        options: dict[str, dict[str, Any]] = {
            "defaults": {},
            "--cache-mb 0": {"cache_mb": 0},
            "--loader-workers 1": {"loader_workers": 1},
        }
        if bf16_supported():
            options["--precision bf16"] = {"precision": "bf16"}
        for crop in (0, 128):
            by_option: dict[str, float] = {}
            for name, extra in options.items():
                run = TrainConfig(
                    data=str(tmp / "ao"),
                    out=str(tmp / f"run-{crop}-{len(by_option)}"),
                    steps=60,
                    batch_size=BATCH,
                    crop=crop,
                    val_every=10**6,
                    checkpoint_every=10**6,
                    **extra,
                )
                by_option[name] = train(run, show_progress=False)["samples_per_s"]
            base = by_option["defaults"]
            cells = [f"{n} {r:6.1f} ({r / base:4.2f}x)" for n, r in by_option.items()]
            print(f"crop {crop:>3}: " + "   ".join(cells))

    print("\n## 4. networks at 768x512, channels-last (one pass per reference channel)")
    for name, spec in EFFECTS.items():
        io = spec.layout
        net = DeepShader(io.in_channels, io.out_channels, spec.u0, spec.levels, spec.kernel)
        ms = network_ms(net, io.in_channels, io.per_frame, torch.device("cpu"))
        print(f"{name:<6} {parameter_count(net):>8,} parameters  x{io.per_frame}  {ms:8.1f} ms")


if __name__ == "__main__":
    main()
