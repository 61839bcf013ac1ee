"""The run folder, one owner of its files: config.json (the resolved recipe), checkpoint.pt
(the last step) and best.pt (chosen on val), metrics.jsonl / metrics.csv and tensorboard/; how
they are written, and how a trained network is read back from the folder alone."""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import io
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import torch

from dsgen.effects import get_effect
from dsgen.effects.base import Layout
from dsgen.learn.config import LEGACY, RENAMED, TrainConfig
from dsgen.learn.model import DeepShader
from dsgen.storage import jsondata, manifest
from dsgen.storage.shards import atomic_write

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter

CONFIG = "config.json"
"""The run's resolved recipe, its data set's path relative to the run."""
LAST = "checkpoint.pt"
"""The checkpoint of the last saved step: what a resume starts from."""

RUN_KEYS = ("effect", "layout", "data_samples")
"""What config.json and the checkpoint hold beside the TrainConfig fields, so that a run folder
works without its data set: the network's effect and layout, the training data's sample counts."""


def run_info(meta: manifest.Manifest) -> dict:
    """The RUN_KEYS of a run trained on the data set of manifest `meta`."""
    return {
        "effect": meta.effect,
        "layout": get_effect(meta.effect).layout.to_json(),
        "data_samples": meta.samples,
    }


def saved_config(d: dict, run: Path) -> TrainConfig:
    """A run's config.json (or a checkpoint's config) as a TrainConfig, settings it predates
    at their old meaning, its data set's path (stored relative to the run) as seen from here."""
    d = {RENAMED.get(k, k): v for k, v in d.items() if k not in RUN_KEYS}
    cfg = TrainConfig(**{**LEGACY, **d})
    return dataclasses.replace(cfg, data=os.path.normpath(Path(run) / cfg.data))


def read_config(run: Path) -> TrainConfig:
    """A run folder's config.json as a TrainConfig; one clear error if it is not a run config."""
    path = Path(run) / CONFIG
    try:
        return saved_config(json.loads(path.read_text()), run)
    except (json.JSONDecodeError, TypeError, UnicodeDecodeError) as e:
        raise ValueError(f"'{path}' is not a dsgen run config ({e})") from e


def stored(cfg: TrainConfig, run: Path) -> dict:
    """A config as config.json and checkpoints store it: the data set's path relative to the
    run folder, so that moving both together keeps it right."""
    return {**dataclasses.asdict(cfg), "data": jsondata.relative(cfg.data, run)}


T = TypeVar("T")


def resolved(value: T | None, name: str) -> T:
    """A setting that `TrainConfig.resolved` fills in; None here is a config never resolved."""
    if value is None:
        raise ValueError(f"TrainConfig.{name} is None: train takes a resolved config")
    return value


def build(cfg: TrainConfig, layout: Layout) -> DeepShader:
    """The network of a resolved config for `layout`."""
    u0, levels = resolved(cfg.u0, "u0"), resolved(cfg.levels, "levels")
    kernel = resolved(cfg.kernel, "kernel")
    return DeepShader(layout.in_channels, layout.out_channels, u0, levels, kernel, cfg.init)


METRICS, METRICS_CSV, TENSORBOARD = "metrics.jsonl", "metrics.csv", "tensorboard"
"""The metrics of every logged step: JSON lines, the same as CSV, TensorBoard events."""
TB_SCALARS = ("loss", "dssim", "samples_per_s", "lr")
"""Metrics rows' keys that TensorBoard plots, per split."""


def read_metrics(run: Path) -> list[dict]:
    """The rows a run's Log wrote to metrics.jsonl, in order."""
    lines = (run / METRICS).read_text().splitlines()
    return [json.loads(x) for x in lines if x.strip()]


class Log:
    """Metrics as JSON lines and CSV; with tensorboard installed
    (`dsgen-deep-shading[tensorboard]`) also TensorBoard scalars (train loss, samples/s and
    learning rate, val loss and DSSIM) and images (network beside reference on val samples).
    Opened at step `step`, rows of later steps
    (logged after the checkpoint that a resume starts from) are dropped, so a resumed run's log
    equals an uninterrupted one's."""

    def __init__(self, run: Path, step: int = 0):
        self.csv_path = run / METRICS_CSV
        for path in (run / METRICS, self.csv_path):
            if path.exists():
                _truncate_rows(path, step)
        self.jsonl = open(run / METRICS, "a")
        self.tb: SummaryWriter | None = None
        if importlib.util.find_spec("tensorboard") is not None:  # optional
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(run / TENSORBOARD), purge_step=step or None)

    def write(self, row: dict) -> None:
        self.jsonl.write(jsondata.dumps(row) + "\n")
        self.jsonl.flush()
        new = not self.csv_path.exists()
        with open(self.csv_path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["step", "split", "loss", "dssim", "samples_per_s"])
            if new:
                w.writeheader()
            w.writerow({k: row.get(k, "") for k in w.fieldnames})
        if self.tb:
            for key in TB_SCALARS:
                if key in row:
                    self.tb.add_scalar(f"{row['split']}/{key}", row[key], row["step"])

    def images(self, step: int, pred: torch.Tensor, target: torch.Tensor) -> None:
        """(B, C, H, W) network outputs beside their references, tone-mapped x / (1 + x) for
        radiance (AO is in [0, 1] already), as TensorBoard images."""
        if self.tb:
            both = torch.cat([pred, target], -1).float().clamp(min=0)
            both = both if both.max() <= 1 else both / (1 + both)
            self.tb.add_images("val/network | reference", both.clamp(0, 1), step)

    def close(self) -> None:
        self.jsonl.close()
        if self.tb:
            self.tb.close()


def _row_step(line: str, csv_row: bool) -> int | None:
    """The step of a metrics row; None for a header or a line cut by a kill."""
    if csv_row:
        first = line.split(",")[0]
        return int(first) if first.isdigit() else None
    try:
        return int(json.loads(line)["step"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        return None


def _truncate_rows(path: Path, step: int) -> None:
    """Keep the header and the rows of steps <= `step` of a metrics file (json lines or csv)."""
    lines = path.read_text().splitlines(keepends=True)
    csv_rows = path.suffix == ".csv"
    keep = lines[:1] if csv_rows else []
    for ln in lines[len(keep) :]:
        s = _row_step(ln, csv_rows)
        if s is not None and s <= step:
            keep.append(ln)
    if keep != lines:
        atomic_write(path, "".join(keep))


def save_checkpoint(
    run: Path,
    model,
    optimiser,
    step: int,
    cfg: TrainConfig,
    train_s: float,
    info: dict,
    name: str = LAST,
) -> None:
    """The run's state after `step` steps and `train_s` seconds of training (over resumes) with
    `info` (`run_info`; for best.pt also its val scores), renamed into place complete as `name`;
    weights that are not finite are never saved."""
    weights = model.state_dict()
    bad = [n for n, p in weights.items() if not torch.isfinite(p).all()]
    if bad:
        raise ValueError(f"step {step}: weights {', '.join(bad)} are not finite; not saved")
    state = {
        "model": weights,
        "optimiser": optimiser.state_dict(),
        "step": step,
        "train_s": train_s,
        "config": stored(cfg, run),
        **info,
    }
    buffer = io.BytesIO()
    torch.save(state, buffer)
    atomic_write(run / name, buffer.getvalue())


BEST = "best.pt"
"""The checkpoint of the lowest val DSSIM so far: what evaluate, shade and export use."""
RULE = "lowest val DSSIM"
"""How best.pt is chosen, as reports say it."""


def load_checkpoint(run: Path, device: str | torch.device = "cpu", name: str = LAST) -> dict:
    """A run's checkpoint (`name`: checkpoint.pt, the last, or best.pt); one clear error if it
    is missing, cut or not a dsgen checkpoint."""
    path = Path(run) / name
    if not (Path(run) / LAST).is_file():
        raise ValueError(f"'{run}' is not a training run (no {LAST})")
    if not path.is_file():
        raise ValueError(f"'{run}' has no {name} (a run without a val split has none)")
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except Exception as e:  # torch raises many kinds for cut, empty or foreign files
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(f"'{path}' is damaged or not a checkpoint ({first})") from e
    if not isinstance(state, dict) or {"model", "optimiser", "step", "config"} - state.keys():
        raise ValueError(f"'{path}' is not a dsgen checkpoint (needs model, step and config)")
    bad = sum(
        int((~torch.isfinite(t)).sum())
        for t in state["model"].values()
        if torch.is_tensor(t) and t.is_floating_point()
    )
    if bad:
        raise ValueError(
            f"'{path}' holds {bad} non-finite weights (NaN or Inf); expected a trained network "
            "(train again, or resume from a checkpoint before it diverged)"
        )
    return state


@dataclass
class Trained:
    """A run folder's network, ready to shade: what it reads and writes, how it was trained."""

    model: DeepShader
    layout: Layout
    cfg: TrainConfig
    effect: str
    step: int
    train_s: float | None
    data_samples: dict | None
    """Samples per split of the training data (None for runs from before it was recorded)."""
    chosen: dict
    """Which checkpoint this is and why: file, step, rule (and its val DSSIM for best.pt)."""


CHECKPOINTS = ("best", "last")


def load_model(run: Path, device: str = "cpu", checkpoint: str = "best") -> Trained:
    """A trained network from its run folder alone (runs from before the checkpoint held the
    effect and layout: with their data set's help): `checkpoint` best (best.pt, chosen on val;
    the last one for a run without validations) or last (checkpoint.pt)."""
    if checkpoint not in CHECKPOINTS:
        raise ValueError(f"--checkpoint must be best or last, got {checkpoint!r}")
    name = BEST if checkpoint == "best" and (Path(run) / BEST).is_file() else LAST
    state = load_checkpoint(run, device, name)
    cfg = saved_config(state["config"], run)
    effect = state.get("effect") or old_run_effect(run, cfg)
    layout = Layout.from_json(state["layout"]) if "layout" in state else get_effect(effect).layout
    model = build(cfg, layout)
    load_weights(model, state["model"])
    rule = RULE if name == BEST else ("last step" if checkpoint == "last" else "last step (no val)")
    chosen = {"file": name, "step": state["step"], "rule": rule}
    if "val" in state:
        chosen["val_dssim"] = state["val"]["dssim"]
    return Trained(
        model.eval(),
        layout,
        cfg,
        effect,
        state["step"],
        state.get("train_s"),
        state.get("data_samples"),
        chosen,
    )


def old_run_effect(run: Path, cfg: TrainConfig) -> str:
    """The effect of a run whose checkpoint predates recording it: its data set's."""
    try:
        return manifest.read(Path(cfg.data)).effect
    except ValueError as e:
        raise ValueError(
            f"'{run}' is from before runs named their effect, and its data set is unreadable "
            f"({e}); retrain or keep it beside its data"
        ) from None


def check_effect(state: dict, effect: str, where: Path) -> None:
    """Refuse a checkpoint of another effect than `effect` (checkpoints before this check
    carry no effect and pass)."""
    if state.get("effect", effect) != effect:
        raise ValueError(f"'{where}' holds a {state['effect']} network; the data set is {effect}")


def load_weights(model: DeepShader, weights: dict) -> None:
    """Load a state dict; checkpoints from before input conditioning get the identity."""
    missing, unexpected = model.load_state_dict(weights, strict=False)
    if unexpected or set(missing) - {"in_shift", "in_scale"}:
        raise ValueError(f"checkpoint does not fit the network: {missing or unexpected}")
