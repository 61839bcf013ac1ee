"""Run times at the paper's frame size (768 x 512, Table 1) and the same-time ladder: the dearest
setting of a classic shader whose time does not exceed the network's, as the paper set HBAO."""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F

from dsgen.baselines.base import BaselineSpec, Frame

WIDTH, HEIGHT = 768, 512
"""Table 1's frame size."""


def time_ms(fn: Callable[[], object], device: torch.device, repeats: int = 3) -> float:
    """Median wall time of `fn()` in milliseconds after one warm-up call (synchronised on CUDA);
    calls slower than a second are timed once, their spread being small next to their length."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    with torch.no_grad():
        t0 = time.perf_counter()
        fn()
        sync()
        if time.perf_counter() - t0 > 1.0:
            repeats = 1
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            sync()
            times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def resize_frame(frame: Frame, height: int = HEIGHT, width: int = WIDTH) -> Frame:
    """The frame's first sample at another size: buffers nearest-resampled, K scaled with them,
    so that Ps still projects to its own pixel (a stand-in frame for timing at 768 x 512)."""
    _, h, w = frame.shape
    buffers = {
        n: F.interpolate(b[:1], size=(height, width), mode="nearest")
        for n, b in frame.buffers.items()
    }
    scale = torch.tensor([width / w, height / h, 1.0], device=frame.device)
    K = frame.K[:1] * scale[:, None]
    return Frame(buffers, K, frame.to_world[:1], frame.effect_params, frame.views[:1])


def network_ms(model: torch.nn.Module, in_channels: int, batch: int, device: torch.device) -> float:
    """The network's time for one 768 x 512 frame: `batch` passes at once (a mono network's colour
    channels, Layout.per_frame), channels-last as the trainer runs it."""
    x = torch.zeros(batch, in_channels, HEIGHT, WIDTH, device=device)
    x = x.contiguous(memory_format=torch.channels_last)
    model = model.to(device, memory_format=torch.channels_last).eval()
    return time_ms(lambda: model(x), device)


def baseline_ms(spec: BaselineSpec, params, frame: Frame) -> float:
    return time_ms(lambda: spec.shade(frame, params), frame.device)


def same_time(spec: BaselineSpec, base, frame: Frame, budget_ms: float) -> dict:
    """Walk the method's ladder from cheap to dear on a 768 x 512 frame and keep the dearest
    setting within `budget_ms` (the cheapest one if none fits); every timing is reported."""
    rungs = spec.ladder or ({},)
    tried, chosen = [], None
    for rung in rungs:
        params = dataclasses.replace(base, **rung)
        ms = baseline_ms(spec, params, frame)
        tried.append({"params": rung, "ms": ms})
        if ms > budget_ms:
            break
        chosen = tried[-1]
    within = chosen is not None
    chosen = chosen or tried[0]
    return {
        "params": dataclasses.asdict(dataclasses.replace(base, **chosen["params"])),
        "ms": chosen["ms"],
        "within_budget": within,
        "ladder": tried,
    }
