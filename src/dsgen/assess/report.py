"""The Table 1 report: one row per trained run, shaped like the paper's table, from the run's
config, checkpoint and `eval-test.json` (written by `dsgen evaluate --same-time`)."""

from __future__ import annotations

import json
from pathlib import Path

from dsgen.effects import get_effect
from dsgen.learn.model import parameter_count
from dsgen.learn.runs import BEST, load_model
from dsgen.storage import manifest

PAPER = {
    "ao": (0.805, 9.0),
    "gi": (0.798, 28.0),
    "dof": (0.959, 27.0),
    "mb": (0.937, 26.0),
    "sss": (0.905, 27.0),
    "aa": (0.982, 1.8),
    "multi": (0.933, 26.0),
    "ibl": (0.973, 21.0),
    "do": (0.589, 26.0),
    "rs": (0.622, 80.0),
}
"""Table 1 of the paper: test SSIM and ms at 768 x 512 (OpenGL, a 2016 GPU)."""


def row(run: Path, split: str = "test") -> dict:
    """One run's Table 1 row; needs eval-<split>.json in the run folder."""
    run = Path(run)
    path = run / f"eval-{split}.json"
    if not path.is_file():
        raise ValueError(f"'{run}' has no {path.name}; run 'dsgen evaluate {run} DATA' first")
    table = json.loads(path.read_text())
    chosen = table.get("run", {}).get("checkpoint", {"file": "checkpoint.pt", "rule": "last"})
    net = load_model(run, checkpoint="best" if chosen["file"] == BEST else "last")
    cfg = net.cfg
    samples = net.data_samples or manifest.read(Path(cfg.data)).samples  # older runs
    spec = get_effect(net.effect)
    overall = table["overall"]
    scores = {k[: -len("_ssim")]: v for k, v in overall.items() if k.endswith("_ssim")}
    classic = {k: v for k, v in scores.items() if k != "trivial"}
    best = max(classic, key=classic.__getitem__) if classic else None
    timed = table.get("same_time", {})
    paper_ssim, paper_ms = PAPER.get(spec.name, (None, None))
    return {
        "effect": spec.name,
        "inputs": ", ".join(spec.inputs),
        "mono": net.layout.mono,
        "u0": cfg.u0,
        "levels": cfg.levels,
        "kernel": cfg.kernel,
        "params": parameter_count(net.model),
        "ssim": overall.get("ssim"),
        "baseline": best,
        "baseline_ssim": classic.get(best),
        "trivial_ssim": scores.get("trivial"),
        "network_ms": timed.get("network_ms"),
        "baseline_ms": timed.get("methods", {}).get(best, {}).get("ms"),
        "same_time": bool(timed) and timed.get("methods", {}).get(best, {}).get("within_budget"),
        "device": timed.get("device"),
        "steps": net.step,
        "chosen": f"step {net.step} ({chosen['rule']})",
        "train_s": net.train_s,
        "samples": samples,
        "test_samples": overall["samples"],
        "holdout": _holdout(run),
        "paper_ssim": paper_ssim,
        "paper_ms": paper_ms,
    }


def _holdout(run: Path) -> tuple[float, float | None, int] | None:
    """(network SSIM, best baseline SSIM, samples) on a held-out set, if evaluated on one."""
    path = run / "eval-holdout.json"
    if not path.is_file():
        return None
    overall = json.loads(path.read_text())["overall"]
    classic = [v for k, v in overall.items() if k.endswith("_ssim") and k != "trivial_ssim"]
    return overall.get("ssim"), max(classic, default=None), overall["samples"]


def _held(h) -> str:
    return "-" if h is None else f"{cell(h[0], '.3f')} / {cell(h[1], '.3f')} ({h[2]})"


def cell(v, fmt: str) -> str:
    """A table cell: the value in its format, '-' where it was not measured."""
    return "-" if v is None else format(v, fmt)


def baseline_ms(r: dict) -> str:
    """A row's baseline ms, marked (over) where even its cheapest setting exceeds the network's."""
    over = "" if r["same_time"] or r["baseline_ms"] is None else " (over)"
    return f"{cell(r['baseline_ms'], '.1f')}{over}"


def markdown(rows: list[dict]) -> str:
    """The rows as a Markdown table, the paper's SSIM and ms beside ours."""
    head = (
        "| effect | inputs | mono | u0 | levels | kernel | params | SSIM | best same-time baseline "
        "| its SSIM | trivial SSIM | network ms | baseline ms | device | checkpoint | train min "
        "| train / test samples | held-out SSIM: network / baseline (samples) | paper SSIM "
        "| paper ms |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(
            f"| {r['effect']} | {r['inputs']} | {'yes' if r['mono'] else 'no'} | {r['u0']} "
            f"| {r['levels']} | {r['kernel']} | {r['params']:,} | {cell(r['ssim'], '.3f')} "
            f"| {r['baseline'] or '-'} | {cell(r['baseline_ssim'], '.3f')} "
            f"| {cell(r['trivial_ssim'], '.3f')} | {cell(r['network_ms'], '.1f')} "
            f"| {baseline_ms(r)} | {r['device'] or '-'} | {r['chosen']} "
            f"| {cell(r['train_s'] / 60 if r['train_s'] is not None else None, '.1f')} "
            f"| {r['samples']['train']} / {r['test_samples']} | {_held(r['holdout'])} "
            f"| {cell(r['paper_ssim'], '.3f')} "
            f"| {cell(r['paper_ms'], 'g')} |"
        )
    return "\n".join(lines)
