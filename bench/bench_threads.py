"""Training and timing beside other work: AO training steps (samples/s) and the AO network's time
at 768 x 512, on a quiet machine and beside competing CPU load that this benchmark starts itself
(busy processes, one per core's worth), at torch's default thread count, at 1 thread, and at the
count dsgen chooses (`--threads 0`); training steps when the load arrives mid-run (busy
processes, or a second training at two threads), at a set count against dsgen's, which chooses
again as it goes (`threads.Refit`); and the same-time walk (network against every AO shader's
ladder, interleaved rounds, medians) quiet and beside that load: the setting each shader gets.
Writes `results/threads.md` and `results/threads.json`."""

from __future__ import annotations

import json
import multiprocessing as mp
import statistics
import subprocess
import sys
import time
from pathlib import Path

from bench_sampler import RESULTS, machine_header

POLICIES = {"torch default": "default", "1 thread": "1", "dsgen (auto)": "0"}
LOADS = (0, 1, 2)
"""Competing busy processes: none, one core's worth, every core of this 2-core machine."""

CHILD = """
import sys, time, torch
sys.path.insert(0, {bench!r})
from bench_train import step_rate
from dsgen import threads
from dsgen.learn.model import DeepShader
from dsgen.assess.timing import network_ms
policy = {policy!r}
if policy != "default":
    torch.set_num_threads(threads.choose(int(policy)).threads)
n = torch.get_num_threads()
rate = step_rate(128, "channels_last", "fp32", steps=24)
ms = network_ms(DeepShader(6, 1, 8, 6, 3), 6, 1, torch.device("cpu"))
print(n, rate, ms)
"""


SAME_TIME = """
import json, sys, tempfile, torch
from pathlib import Path
sys.path.insert(0, {bench!r})
from bench_baselines import frame_of
from dsgen import backend, threads
from dsgen.assess import timing
from dsgen.assess.baselines import for_effect
from dsgen.learn.model import DeepShader
from dsgen.pipeline.plan import RenderConfig
from dsgen.pipeline.run import render_dataset
torch.set_num_threads(threads.choose(0).threads)
backend.variant()
with tempfile.TemporaryDirectory() as tmp:
    cfg = RenderConfig(effect="ao", scenes=("office",), test_views=1, res=64, test_spp=4,
                       shard_size=1)
    render_dataset(cfg, Path(tmp) / "ao", show_progress=False)
    frame = frame_of(Path(tmp) / "ao", torch.device("cpu"))
net = timing.network_pass(DeepShader(6, 1, 8, 6, 3), 6, 3, torch.device("cpu"))
methods = {{m.name: (m, m.params()) for m in for_effect("ao") if m.name != "trivial"}}
got = timing.same_time(net, methods, frame)
print(json.dumps({{"threads": torch.get_num_threads(), "network_ms": got["network_ms"],
    "busy_cores": got["busy_cores"], "chosen": {{n: [m["params"], m["ms"], m["within_budget"]]
    for n, m in got["methods"].items()}}}}))
"""


MIDRUN = """
import sys, time, torch
sys.path.insert(0, {bench!r})
from bench_train import unet_step
from dsgen import threads
policy, seconds = {policy!r}, {seconds!r}
choice = threads.choose(int(policy))
torch.set_num_threads(choice.threads)
refit = threads.Refit(choice)
step = unet_step(128)
step()  # warm-up
t0, steps = time.perf_counter(), []
print("started", flush=True)
while time.perf_counter() - t0 < seconds:
    step()
    refit()
    steps.append((time.perf_counter() - t0, torch.get_num_threads()))
print(steps)
"""
COMPETITOR = """
import sys, torch
sys.path.insert(0, {bench!r})
from bench_train import unet_step
torch.set_num_threads(2)
step = unet_step(128)
while True:
    step()
"""
MIDRUN_LOADS: dict[str, int | str] = {"2 busy processes": 2, "a training at 2 threads": "training"}
MIDRUN_POLICIES = {"2 threads set": "2", "dsgen (auto)": "0"}
LOAD_AT_S, RUN_S = 10.0, 45.0
"""The load starts this long after the first step; the run lasts this long."""


def midrun(policy: str, load: int | str) -> dict:
    """Training steps in a fresh process; `load` starts beside it LOAD_AT_S after its first
    step. Samples/s before the load, and from one refit interval after it to the end."""
    import ast

    from dsgen import threads

    bench = str(Path(__file__).parent)
    code = MIDRUN.format(bench=bench, policy=policy, seconds=RUN_S)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "started"
    time.sleep(LOAD_AT_S)
    if load == "training":
        hogs: list = [subprocess.Popen([sys.executable, "-c", COMPETITOR.format(bench=bench)])]
    else:
        hogs = [mp.Process(target=spin, daemon=True) for _ in range(int(load))]
        for h in hogs:
            h.start()
    try:
        steps = ast.literal_eval(child.stdout.read().strip().splitlines()[-1])
        child.wait()
    finally:
        for h in hogs:
            h.terminate()
            (h.wait if isinstance(h, subprocess.Popen) else h.join)()
    settled = LOAD_AT_S + threads.REFIT_S + 2.0
    before = [t for t, _ in steps if t < LOAD_AT_S]
    after = [t for t, _ in steps if t >= settled]
    return {
        "quiet_samples_per_s": 8 * (len(before) - 1) / (before[-1] - before[0]),
        "loaded_samples_per_s": 8 * (len(after) - 1) / (after[-1] - after[0]),
        "threads_before": steps[0][1],
        "threads_after": steps[-1][1],
    }


def same_time_under(load: int) -> dict:
    """The same-time walk in a fresh process, `load` busy processes beside it."""
    hogs = [mp.Process(target=spin, daemon=True) for _ in range(load)]
    for h in hogs:
        h.start()
    time.sleep(0.5 if load else 0)
    try:
        code = SAME_TIME.format(bench=str(Path(__file__).parent))
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
    finally:
        for h in hogs:
            h.terminate()
            h.join()
    return json.loads(out.strip().splitlines()[-1])


def spin() -> None:
    while True:
        pass


def run(policy: str, load: int) -> dict:
    """One measurement in a fresh process, `load` busy processes running beside it."""
    hogs = [mp.Process(target=spin, daemon=True) for _ in range(load)]
    for h in hogs:
        h.start()
    time.sleep(0.5 if load else 0)
    try:
        code = CHILD.format(bench=str(Path(__file__).parent), policy=policy)
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.split()
    finally:
        for h in hogs:
            h.terminate()
            h.join()
    return {"threads": int(out[0]), "samples_per_s": float(out[1]), "network_ms": float(out[2])}


RUNG_KEYS = ("directions", "steps", "slices", "samples", "blur", "radius_px", "taps")
"""The settings a ladder rung varies, shown in the same-time table."""
REPEATS = 3
"""Rounds over every (policy, load); each figure is the median of its rounds."""


def main() -> None:
    rounds = [
        {name: {load: run(p, load) for load in LOADS} for name, p in POLICIES.items()}
        for _ in range(REPEATS)
    ]
    results = {
        name: {
            load: {
                k: statistics.median(r[name][load][k] for r in rounds)
                for k in rounds[0][name][load]
            }
            for load in LOADS
        }
        for name in POLICIES
    }
    quiet = results["torch default"][0]
    head = machine_header("threads beside other work: AO training step and network time")
    lines = [
        *head,
        "",
        "AO training step (batch 8, 128 x 128 crops, channels-last fp32) in samples/s, and the AO",
        "network's time for one 768 x 512 frame in ms, with 0, 1 or 2 busy processes (`while True:",
        "pass`) started beside it; medians of 3 rounds over all cells; in brackets: the ratio to",
        "torch's default on a quiet machine.",
        "",
        "| threads | load | threads used | samples/s | ms per frame |",
        "|---|---|---|---|---|",
    ]
    for name, by_load in results.items():
        for load, r in by_load.items():
            rate, ms = r["samples_per_s"], r["network_ms"]
            lines.append(
                f"| {name} | {load} busy | {r['threads']} | {rate:.1f} "
                f"({rate / quiet['samples_per_s']:.2f}x) | {ms:.0f} "
                f"({quiet['network_ms'] / ms:.2f}x) |"
            )
    moved = {
        name: {lname: midrun(p, load) for lname, load in MIDRUN_LOADS.items()}
        for name, p in MIDRUN_POLICIES.items()
    }
    lines += [
        "",
        f"Load arriving mid-run: the same steps, and {LOAD_AT_S:g} s after the first one the load",
        "starts beside them; samples/s before it and from one refit interval after it to the",
        f"end of the {RUN_S:g} s run; in brackets: loaded against before.",
        "",
        "| threads | load arriving | threads before / after | samples/s before | after |",
        "|---|---|---|---|---|",
    ]
    for name, arrivals in moved.items():
        for lname, r in arrivals.items():
            q, b = r["quiet_samples_per_s"], r["loaded_samples_per_s"]
            lines.append(
                f"| {name} | {lname} | {r['threads_before']} / {r['threads_after']} | {q:.1f} "
                f"| {b:.1f} ({b / q:.2f}x) |"
            )
    walks = {load: same_time_under(load) for load in LOADS}
    lines += [
        "",
        "Same time (AO, mono network at 768 x 512 against each shader's ladder; interleaved",
        "rounds, medians): the setting each shader gets, quiet and beside the busy processes.",
        "",
        "| load | threads | network ms | busy cores seen | "
        + " | ".join(walks[0]["chosen"])
        + " |",
        "|---|---|---|---|" + "---|" * len(walks[0]["chosen"]),
    ]
    for load, w in walks.items():
        cells = [
            " ".join(f"{k}={v}" for k, v in params.items() if k in RUNG_KEYS)
            + f" ({ms:.0f} ms)"
            + ("" if within else " over")
            for params, ms, within in w["chosen"].values()
        ]
        lines.append(
            f"| {load} busy | {w['threads']} | {w['network_ms']:.0f} | {w['busy_cores']:.1f} | "
            + " | ".join(cells)
            + " |"
        )
    print("\n".join(lines))
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "threads.md").write_text("\n".join(lines) + "\n")
    (RESULTS / "threads.json").write_text(
        json.dumps(
            {
                "header": head,
                "results": results,
                "rounds": rounds,
                "midrun": moved,
                "same_time": walks,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
