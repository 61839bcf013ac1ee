"""Run times at the paper's frame size (768 x 512, Table 1) and the same-time ladder: the dearest
setting of a classic shader whose time does not exceed the network's, as the paper set HBAO."""

from __future__ import annotations

import dataclasses
import functools
import statistics
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F

from dsgen import threads
from dsgen.assess.baselines.base import BaselineSpec, Frame

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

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


def network_pass(
    model: torch.nn.Module, in_channels: int, batch: int, device: torch.device
) -> Callable[[], object]:
    """One 768 x 512 frame through the network: `batch` passes at once (a mono network's colour
    channels, Layout.per_frame), channels-last as the trainer runs it."""
    x = torch.zeros(batch, in_channels, HEIGHT, WIDTH, device=device)
    x = x.contiguous(memory_format=torch.channels_last)
    # Module.to's overloads lack memory_format, which it takes
    model = model.to(device, memory_format=torch.channels_last).eval()  # type: ignore[call-overload]
    return functools.partial(model, x)


def network_ms(model: torch.nn.Module, in_channels: int, batch: int, device: torch.device) -> float:
    """The network's time for one 768 x 512 frame (`network_pass`)."""
    return time_ms(network_pass(model, in_channels, batch, device), device)


def baseline_ms(spec: BaselineSpec, params, frame: Frame) -> float:
    return time_ms(lambda: spec.shade(frame, params), frame.device)


ROUNDS = 5
"""Rounds of interleaved same-time timings; each setting's time is its median over them."""


def _once(fn: Callable[[], object], sync: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    sync()
    return (time.perf_counter() - t0) * 1e3


def interleaved_ms(
    fns: dict[str, Callable[[], object]], device: torch.device, rounds: int = ROUNDS
) -> dict[str, float]:
    """Each call's median time in ms over `rounds` rounds that run every call once in turn,
    after one warm-up each: a change in the machine's load touches all of them alike."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    times: dict[str, list[float]] = {name: [] for name in fns}
    with torch.no_grad():
        for fn in fns.values():
            _once(fn, sync)
        for _ in range(rounds):
            for name, fn in fns.items():
                times[name].append(_once(fn, sync))
    return {name: statistics.median(t) for name, t in times.items()}


def same_time(
    network: Callable[[], object],
    methods: dict[str, tuple[BaselineSpec, DataclassInstance]],
    frame: Frame,
    rounds: int = ROUNDS,
) -> dict:
    """The network's time and, per method, the dearest ladder setting whose time does not exceed
    it (the cheapest one if none fits), on a 768 x 512 `frame`. A first pass walks each ladder
    from cheap to dear up to its first setting over the network's time; then `rounds` - 1 rounds
    time the network and every walked setting once each in turn, and every time is the median
    of its rounds, so that a change in the machine's load touches all of them alike. Also
    returns the cores' worth of work that other processes did meanwhile ('busy_cores')."""
    sync = torch.cuda.synchronize if frame.device.type == "cuda" else (lambda: None)
    watch = threads.Watch()
    walked: dict[str, list[tuple[dict, Callable[[], object], list[float]]]] = {}
    with torch.no_grad():
        _once(network, sync)  # warm-up
        net_times = [_once(network, sync)]
        for name, (spec, base) in methods.items():
            walked[name] = []
            for rung in spec.ladder or ({},):
                params = dataclasses.replace(base, **rung)
                fn: Callable[[], object] = functools.partial(spec.shade, frame, params)
                _once(fn, sync)  # warm-up
                walked[name].append((rung, fn, [_once(fn, sync)]))
                if walked[name][-1][2][0] > net_times[0]:
                    break
        for _ in range(rounds - 1):
            net_times.append(_once(network, sync))
            for rungs in walked.values():
                for _, fn, times in rungs:
                    times.append(_once(fn, sync))
    net_ms = statistics.median(net_times)
    chosen = {
        name: _dearest(methods[name][1], [(r, statistics.median(t)) for r, _, t in rungs], net_ms)
        for name, rungs in walked.items()
    }
    return {"network_ms": net_ms, "methods": chosen, "busy_cores": watch.others()}


def _dearest(base: DataclassInstance, ladder: list[tuple[dict, float]], budget_ms: float) -> dict:
    """The dearest of the timed settings within `budget_ms` (the cheapest if none is), with
    every setting's time."""
    within = [(r, ms) for r, ms in ladder if ms <= budget_ms]
    rung, ms = within[-1] if within else ladder[0]
    return {
        "params": dataclasses.asdict(dataclasses.replace(base, **rung)),
        "ms": ms,
        "within_budget": bool(within),
        "ladder": [{"params": r, "ms": t} for r, t in ladder],
    }
