"""Classic screen-space shaders against the Deep Shaders, side by side in one run: each method's
time for one 768 x 512 frame (Table 1's size) at its default, its presets and the dearest rung
of its same-time ladder, next to the effect's network (mono: one pass per reference channel),
on the CPU and, where present, on CUDA. Frames are rendered scenes resampled to 768 x 512."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path
from typing import cast

import torch
from bench_ao import header

from dsgen import backend
from dsgen.assess import timing
from dsgen.assess.baselines import Frame, for_effect
from dsgen.assess.evaluate import device_name
from dsgen.effects import EFFECTS
from dsgen.learn.loader import ShardDataset
from dsgen.learn.model import DeepShader
from dsgen.pipeline.config import EffectName
from dsgen.pipeline.plan import RenderConfig
from dsgen.storage import manifest

SCENE = "office"
"""A test scene: every method sees real geometry and materials."""


def frame_of(ds: Path, device: torch.device) -> Frame:
    _, arrays, _, info = next(iter(ShardDataset(ds, "test", loop=False, shuffle=0).samples()))
    frame = Frame.of([(arrays, info)], manifest.read(ds).config["params"], device)
    return timing.resize_frame(frame)


def main() -> None:
    from dsgen.pipeline.run import render_dataset

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cuda-only", action="store_true", help="skip the CPU (a GPU check)")
    cuda_only = parser.parse_args().cuda_only
    if cuda_only and not torch.cuda.is_available():
        print("bench_baselines: --cuda-only needs a CUDA device; torch sees none", file=sys.stderr)
        sys.exit(2)
    backend.variant()
    header("dsgen baselines benchmark: ms per 768 x 512 frame")
    devices = [] if cuda_only else [torch.device("cpu")]
    devices += [torch.device("cuda")] if torch.cuda.is_available() else []
    with tempfile.TemporaryDirectory() as tmp:
        for effect, spec in EFFECTS.items():
            methods = [m for m in for_effect(effect) if m.name != "trivial"]
            if not methods:
                continue
            cfg = RenderConfig(
                effect=cast(EffectName, effect),
                scenes=(SCENE,),
                test_views=1,
                res=256,
                test_spp=16,
                shard_size=1,
            )
            render_dataset(cfg, Path(tmp) / effect, show_progress=False)
            io = spec.layout
            net = DeepShader(io.in_channels, io.out_channels, spec.u0, spec.levels, spec.kernel)
            for device in devices:
                frame = frame_of(Path(tmp) / effect, device)
                net_ms = timing.network_ms(net, io.in_channels, io.per_frame, device)
                print(f"\n## {effect} on {device_name(device)}: network {net_ms:.1f} ms")
                for m in methods:
                    settings = {"default": {}, **m.presets}
                    if m.ladder:
                        settings["ladder top"] = m.ladder[-1]
                        settings["ladder bottom"] = m.ladder[0]
                    for label, values in settings.items():
                        p = dataclasses.replace(m.params(), **values)
                        ms = timing.baseline_ms(m, p, frame)
                        knobs = " ".join(f"{k}={v}" for k, v in values.items()) or "-"
                        print(
                            f"  {m.name:<16} {label:<13} {ms:9.1f} ms  {ms / net_ms:6.2f} x "
                            f"network   {knobs}"
                        )


if __name__ == "__main__":
    main()
