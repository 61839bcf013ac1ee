"""Training steps with glibc's default malloc against `dsgen.heap.keep_freed_memory` (what `dsgen
train` sets), side by side: a dof-shaped u0-16 step (batch 8, 128 x 128 crops, channels-last, DSSIM,
Adam) at 2 threads, each setting in processes of its own, alternated. Writes results/heap.md."""

from __future__ import annotations

import statistics
import subprocess
import sys
from pathlib import Path

from bench_sampler import RESULTS, machine_header

STEP = """
import resource, sys, time
import torch
sys.path.insert(0, {bench!r})
from bench_train import DOF_NET, unet_step
from dsgen import heap
if sys.argv[1] == "keep":
    assert heap.keep_freed_memory()
torch.set_num_threads(2)
step = unet_step(128, net_shape=DOF_NET)
for _ in range(10):
    step()
n = int(sys.argv[2])
r0, t = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
for _ in range(n):
    step()
s, r1 = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF)
print(n / s, (r1.ru_minflt - r0.ru_minflt) / n, (r1.ru_stime - r0.ru_stime) / s)
"""
MODES = ("default", "keep")


def measure(mode: str, steps: int) -> tuple[float, float, float]:
    """Steps/s, minor page faults per step and system CPU seconds per second of one process."""
    got = subprocess.run(
        [sys.executable, "-c", STEP.format(bench=str(Path(__file__).parent)), mode, str(steps)],
        capture_output=True,
        text=True,
        check=True,
    )
    rate, faults, sys_s = map(float, got.stdout.split())
    return rate, faults, sys_s


def main() -> None:
    rounds, steps = 3, 60
    runs: dict[str, list[tuple[float, float, float]]] = {m: [] for m in MODES}
    for i in range(rounds):
        for mode in MODES:
            runs[mode].append(measure(mode, steps))
            print(f"bench_heap: round {i + 1}/{rounds} {mode} done", file=sys.stderr)
    med = {m: [statistics.median(r[k] for r in runs[m]) for k in range(3)] for m in MODES}
    lines = [
        *machine_header("Training step: glibc malloc default against keep_freed_memory"),
        "",
        f"Command: `cd bench && ../.venv/bin/python bench_heap.py` ({rounds} alternated rounds "
        f"of {steps} steps per setting, medians; a dof-shaped u0-16 step at 2 threads).",
        "",
        "| malloc | steps/s | page faults per step | system CPU (cores) | speed against default |",
        "|---|---|---|---|---|",
    ]
    for m in MODES:
        rate, faults, sys_s = med[m]
        lines.append(
            f"| {m} | {rate:.2f} | {faults:,.0f} | {sys_s:.2f} | {rate / med['default'][0]:.2f}x |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "heap.md").write_text(text)


if __name__ == "__main__":
    main()
