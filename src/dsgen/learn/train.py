"""Training a Deep Shader on dsgen shards (paper Sec. 4.2): DSSIM loss, ADADELTA, no renderer.

Steps: (1) resolve the config and save it in the run folder, (2) build the network from the
effect's Table 1 row, (3) stream examples from the shards, (4) train with checkpoints, validation
and logs, resuming from the last checkpoint when asked.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import torch
from torch.utils.data import DataLoader

from dsgen import threads
from dsgen.effects import get_effect
from dsgen.effects.base import Layout
from dsgen.learn.config import (
    CONTINUATION,
    LEGACY,
    RENAMED,
    TrainConfig,
    pick_device,
)
from dsgen.learn.loader import ShardDataset, input_statistics
from dsgen.learn.losses import dssim, get_loss
from dsgen.learn.model import DeepShader, parameter_count
from dsgen.progress import Bar
from dsgen.stopping import Interrupted, Requests
from dsgen.storage import jsondata, manifest
from dsgen.storage.shards import atomic_write

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter

RUN_KEYS = ("effect", "layout", "data_samples")
"""What config.json and the checkpoint hold beside the TrainConfig fields, so that a run folder
works without its data set: the network's effect and layout, the training data's sample counts."""


def run_info(meta: dict) -> dict:
    """The RUN_KEYS of a run trained on the data set of manifest `meta`."""
    return {
        "effect": meta["effect"],
        "layout": get_effect(meta["effect"]).layout.to_json(),
        "data_samples": meta["samples"],
    }


def saved_config(d: dict, run: Path) -> TrainConfig:
    """A run's config.json (or a checkpoint's config) as a TrainConfig, settings it predates
    at their old meaning, its data set's path (stored relative to the run) as seen from here."""
    d = {RENAMED.get(k, k): v for k, v in d.items() if k not in RUN_KEYS}
    cfg = TrainConfig(**{**LEGACY, **d})
    return dataclasses.replace(cfg, data=os.path.normpath(Path(run) / cfg.data))


def stored(cfg: TrainConfig, run: Path) -> dict:
    """A config as config.json and checkpoints store it: the data set's path relative to the
    run folder, so that moving both together keeps it right."""
    return {**dataclasses.asdict(cfg), "data": jsondata.relative(cfg.data, run)}


def resumed(cfg: TrainConfig, saved: TrainConfig) -> TrainConfig:
    """The saved recipe with this call's continuation settings. A recipe setting given now that
    differs from the run's is refused: resuming never silently changes how a run trains."""
    default = TrainConfig(data=cfg.data, out=cfg.out)
    clash = [
        f"--{f.name.replace('_', '-')} {getattr(saved, f.name)} (now {getattr(cfg, f.name)})"
        for f in dataclasses.fields(cfg)
        if f.name not in CONTINUATION
        and getattr(cfg, f.name) not in (getattr(default, f.name), getattr(saved, f.name))
    ]
    if clash:
        raise ValueError(
            f"'{cfg.out}' was trained with {', '.join(clash)}; a resumed run keeps its recipe "
            "(choose another --out to change it)"
        )
    return dataclasses.replace(saved, **{k: getattr(cfg, k) for k in CONTINUATION})


def cpu_has_bf16() -> bool:
    """Whether this CPU computes in bfloat16 natively (AVX-512 BF16 or AMX): the flags Linux
    lists in /proc/cpuinfo (elsewhere: no)."""
    info = Path("/proc/cpuinfo")
    flags = set(info.read_text().split()) if info.is_file() else set()
    return bool(flags & {"avx512_bf16", "amx_bf16"})


def autocast_dtype(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype of a --precision on a device; None: full fp32. 'auto': fp16 on CUDA,
    bf16 on CPUs with native bfloat16 (faster here, the same SSIM: README), else
    fp32."""
    if precision == "auto":
        if device.type == "cuda":
            precision = "fp16"
        else:
            precision = "bf16" if cpu_has_bf16() else "fp32"
    return {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}[precision]


T = TypeVar("T")


def _resolved(value: T | None, name: str) -> T:
    """A setting that `TrainConfig.resolved` fills in; None here is a config never resolved."""
    if value is None:
        raise ValueError(f"TrainConfig.{name} is None: train takes a resolved config")
    return value


def build(cfg: TrainConfig, layout: Layout) -> DeepShader:
    """The network of a resolved config for `layout`."""
    u0, levels = _resolved(cfg.u0, "u0"), _resolved(cfg.levels, "levels")
    kernel = _resolved(cfg.kernel, "kernel")
    return DeepShader(layout.in_channels, layout.out_channels, u0, levels, kernel, cfg.init)


def _optimiser(cfg: TrainConfig, params):
    lr = _resolved(cfg.lr, "lr")
    if cfg.optimiser == "adadelta":
        return torch.optim.Adadelta(params, lr=lr, rho=0.9)
    if cfg.optimiser == "adam":
        return torch.optim.Adam(params, lr=lr)
    return torch.optim.SGD(params, lr=lr, momentum=0.9)


def _batches(ds: ShardDataset, cfg: TrainConfig):
    loader = DataLoader(
        ds,
        batch_size=cfg.batch_size,
        num_workers=cfg.loader_workers,
        persistent_workers=cfg.loader_workers > 0,
    )
    return iter(loader)


TB_SCALARS = ("loss", "dssim", "samples_per_s", "lr")
"""Metrics rows' keys that TensorBoard plots, per split."""


class Log:
    """Metrics as JSON lines and CSV; with tensorboard installed
    (`dsgen-deep-shading[tensorboard]`) also TensorBoard scalars (train loss, samples/s and
    learning rate, val loss and DSSIM) and images (network beside reference on val samples).
    Opened at step `step`, rows of later steps
    (logged after the checkpoint that a resume starts from) are dropped, so a resumed run's log
    equals an uninterrupted one's."""

    def __init__(self, run: Path, step: int = 0):
        self.csv_path = run / "metrics.csv"
        for path in (run / "metrics.jsonl", self.csv_path):
            if path.exists():
                _truncate_rows(path, step)
        self.jsonl = open(run / "metrics.jsonl", "a")
        self.tb: SummaryWriter | None = None
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # tensorboard is optional
            pass
        else:
            self.tb = SummaryWriter(str(run / "tensorboard"), purge_step=step or None)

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
    name: str = "checkpoint.pt",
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


def load_checkpoint(
    run: Path, device: str | torch.device = "cpu", name: str = "checkpoint.pt"
) -> dict:
    """A run's checkpoint (`name`: checkpoint.pt, the last, or best.pt); one clear error if it
    is missing, cut or not a dsgen checkpoint."""
    path = Path(run) / name
    if not (Path(run) / "checkpoint.pt").is_file():
        raise ValueError(f"'{run}' is not a training run (no checkpoint.pt)")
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
    name = BEST if checkpoint == "best" and (Path(run) / BEST).is_file() else "checkpoint.pt"
    state = load_checkpoint(run, device, name)
    cfg = saved_config(state["config"], run)
    effect = state.get("effect") or old_run_effect(run, cfg)
    layout = Layout.from_json(state["layout"]) if "layout" in state else get_effect(effect).layout
    model = build(cfg, layout)
    _load_weights(model, state["model"])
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
        return manifest.read(Path(cfg.data))["effect"]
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


def _load_weights(model: DeepShader, weights: dict) -> None:
    """Load a state dict; checkpoints from before input conditioning get the identity."""
    missing, unexpected = model.load_state_dict(weights, strict=False)
    if unexpected or set(missing) - {"in_shift", "in_scale"}:
        raise ValueError(f"checkpoint does not fit the network: {missing or unexpected}")


def validate(model, ds: ShardDataset, cfg: TrainConfig, loss_fn, device) -> dict:
    """Mean loss and DSSIM over `val_batches` batches of a fixed validation stream."""
    model.eval()
    total, d, n = 0.0, 0.0, 0
    with torch.no_grad():
        for i, (x, y) in enumerate(DataLoader(ds, batch_size=cfg.batch_size)):
            if i >= cfg.val_batches:
                break
            pred = model(x.to(device))
            total += loss_fn(pred, y.to(device)).item() * len(x)
            d += float(dssim(pred, y.to(device)).sum())
            n += len(x)
    model.train()
    return {"loss": total / max(n, 1), "dssim": d / max(n, 1)}


def val_images(model, ds: ShardDataset, device, n: int = 4) -> tuple[torch.Tensor, torch.Tensor]:
    """The network's output and the reference of the first `n` examples of the val stream."""
    x, y = next(iter(DataLoader(ds, batch_size=n)))
    model.eval()
    with torch.no_grad():
        pred = model(x.to(device)).cpu()
    model.train()
    return pred, y


def distributed(device: torch.device) -> tuple[int, int]:
    """(rank, world size); under torchrun, joins the process group (gloo on CPU, nccl on GPU)."""
    import os

    world = int(os.environ.get("WORLD_SIZE", 1))
    if world > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return (torch.distributed.get_rank(), world) if world > 1 else (0, 1)


def open_run(cfg: TrainConfig, resume: bool) -> tuple[TrainConfig, dict]:
    """The resolved config of a run (its saved recipe when resuming) and the data set's
    manifest, read once; every check before anything is written."""
    run = Path(cfg.out)
    if run.exists() and not run.is_dir():
        raise ValueError(f"--out '{run}' is a file; expected a folder")
    saved = run / "config.json"
    if saved.exists() and not resume:
        raise ValueError(f"'{run}' holds a run already; pass --resume or choose another --out")
    if saved.exists():
        try:
            old = saved_config(json.loads(saved.read_text()), run)
        except (json.JSONDecodeError, TypeError) as e:
            raise ValueError(f"'{saved}' is not a dsgen run config ({e})") from e
        cfg = resumed(cfg, old)
        if cfg.threads == 0:  # the count it trained with: the same floats as uninterrupted
            cfg = dataclasses.replace(cfg, threads=old.threads)
    meta = manifest.read(Path(cfg.data))  # the one read of dataset.json
    return cfg.resolved(meta), meta


@dataclass
class Session:
    """A run's live state: the network (and its DDP wrapper), optimiser, schedule, where it
    stands, and its data."""

    model: DeepShader
    net: torch.nn.Module
    optimiser: torch.optim.Optimizer
    schedule: torch.optim.lr_scheduler.LRScheduler | None
    step: int
    before_s: float
    """Training seconds of earlier calls (resumes)."""
    train_ds: ShardDataset
    val_ds: ShardDataset | None
    best_dssim: float
    """best.pt's val DSSIM (inf before the first validation)."""


def _best_dssim(run: Path, resume: bool) -> float:
    """The val DSSIM that best.pt holds, the record a resumed run must beat to replace it."""
    if not resume or not (run / BEST).is_file():
        return math.inf
    return float(load_checkpoint(run, "cpu", BEST).get("val", {}).get("dssim", math.inf))


def restore(
    cfg: TrainConfig, meta: dict, resume: bool, device: torch.device, world: int, rank: int
) -> Session:
    """The network, optimiser and data of a run: from its checkpoint when resuming, else new
    (input statistics from the data set)."""
    run = Path(cfg.out)
    torch.manual_seed(cfg.seed)
    model = build(cfg, get_effect(meta["effect"]).layout)
    # 1.7-2x faster convolutions on CPU; Module.to's overloads lack memory_format (torch has it)
    model.to(device, memory_format=torch.channels_last)  # type: ignore[call-overload]
    optimiser = _optimiser(cfg, model.parameters())
    step, before_s = 0, 0.0
    if resume and (run / "checkpoint.pt").exists():
        state = load_checkpoint(run, device)
        check_effect(state, meta["effect"], run)
        _load_weights(model, state["model"])
        optimiser.load_state_dict(state["optimiser"])
        step, before_s = state["step"], state.get("train_s", 0.0)
    elif cfg.normalise == "stats":  # a checkpoint holds its own statistics
        shift, scale = input_statistics(Path(cfg.data), meta=meta)
        model.in_shift.copy_(shift)
        model.in_scale.copy_(scale)
    schedule = None
    if cfg.schedule == "cosine":
        done = step  # resumed runs continue the curve where they stopped
        schedule = torch.optim.lr_scheduler.LambdaLR(
            optimiser,
            lambda s: 0.5 * (1 + math.cos(math.pi * min(s + done, cfg.steps) / cfg.steps)),
        )
    train_ds = ShardDataset(
        Path(cfg.data),
        "train",
        cfg.augment == "online",
        cfg.seed + step,
        crop=cfg.crop,
        cache_mb=cfg.cache_mb,
        meta=meta,
    )
    has_val = rank == 0 and any(s["path"].startswith("val/") for s in meta["shards"])
    val_ds = (
        ShardDataset(Path(cfg.data), "val", seed=1234, loop=False, meta=meta) if has_val else None
    )
    net = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model
    best = _best_dssim(run, resume)
    return Session(model, net, optimiser, schedule, step, before_s, train_ds, val_ds, best)


def train(cfg: TrainConfig, resume: bool = False, show_progress: bool = True) -> dict:
    """Run (or continue) training; the last metrics. Under torchrun every rank trains on its
    share of the shards (DDP); rank 0 writes the config, checkpoints and logs."""
    cfg, meta = open_run(cfg, resume)
    with threads.using(cfg.threads) as choice:
        cfg = dataclasses.replace(cfg, threads=choice.threads)
        return _train(cfg, meta, resume, show_progress, choice.reason)


def _train(cfg: TrainConfig, meta: dict, resume: bool, show_progress: bool, why: str) -> dict:
    device = pick_device(cfg.device)
    rank, world = distributed(device)
    if device.type == "cuda" and world > 1:
        device = torch.device("cuda", rank % torch.cuda.device_count())
    session = restore(cfg, meta, resume, device, world, rank)
    val_spp, test_spp = meta["spp"]["val"], meta["spp"]["test"]
    if session.val_ds and val_spp < test_spp:
        print(
            f"note: val references have {val_spp} spp (test {test_spp}); their noise caps the "
            "validation loss, `dsgen evaluate --split test` measures quality "
            "(render with --val-spp to validate against cleaner ones)",
            file=sys.stderr,
        )
    if world > 1:
        torch.distributed.barrier()  # every rank checked before rank 0 writes
    run = Path(cfg.out)
    if rank == 0:
        run.mkdir(parents=True, exist_ok=True)
        saved = {**stored(cfg, run), **run_info(meta)}
        atomic_write(run / "config.json", json.dumps(saved, indent=2))
        if device.type == "cpu":  # said once the run folder is there: errors stay one line
            print(f"train: {cfg.threads} CPU threads ({why})", file=sys.stderr)
    log = Log(run, session.step) if rank == 0 else None
    try:
        last = loop(cfg, session, device, rank, log, val_spp, run_info(meta), show_progress)
    finally:
        if log:
            log.close()
    if world > 1:
        torch.distributed.barrier()
        # Leave the group before exit: a rank whose gloo threads outlived it aborted at exit
        # ("terminate called without an active exception", exit -6) now and then.
        torch.distributed.destroy_process_group()
    return last


def loop(
    cfg: TrainConfig,
    s: Session,
    device: torch.device,
    rank: int,
    log: Log | None,
    val_spp: int,
    info: dict,
    show_progress: bool,
) -> dict:
    """Optimiser steps up to `cfg.steps`, with logs, validation and checkpoints on rank 0; the
    last metrics."""
    run = Path(cfg.out)
    amp = autocast_dtype(cfg.precision, device)
    scaler = torch.amp.GradScaler("cuda", enabled=amp == torch.float16)
    loss_fn = get_loss(cfg.loss)
    batches = _batches(s.train_ds, cfg)
    step = s.step
    last: dict[str, Any] = {"step": step, "params": parameter_count(s.model)}
    with (
        Bar("train", cfg.steps, "steps", step, show_progress and rank == 0) as bar,
        Requests() as stop,
    ):
        t0, seen = time.perf_counter(), 0
        while step < cfg.steps:
            x, y = next(batches)  # (B, C_in, H, W), (B, C_out, H, W)
            x, y = x.to(device, memory_format=torch.channels_last), y.to(device)
            with torch.autocast(device.type, dtype=amp, enabled=amp is not None):
                pred = s.net(x)
            loss = loss_fn(pred.float(), y)
            if not torch.isfinite(loss):
                raise ValueError(
                    f"loss is {loss.item()} at step {step + 1} (diverged, or NaN/Inf in the data: "
                    "run `dsgen verify`); stopped, checkpoint.pt keeps the last saved step"
                )
            s.optimiser.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.step(s.optimiser)
            scaler.update()
            if s.schedule:
                s.schedule.step()
            step, seen = step + 1, seen + len(x)
            rate = seen / (time.perf_counter() - t0)
            bar.advance(info=f"loss {loss.item():.4f}, {rate:.1f} samples/s")
            elapsed = s.before_s + time.perf_counter() - t0
            last = {
                "step": step,
                "split": "train",
                "loss": loss.item(),
                "samples_per_s": rate,
                "lr": s.optimiser.param_groups[0]["lr"],
                "train_s": elapsed,
            }
            if step % cfg.checkpoint_every == 0:
                # The stream restarts from (seed, step) at every checkpoint, as a resumed run
                # starts it, so a run killed and resumed trains on the same batches.
                s.train_ds.seed = cfg.seed + step
                batches = _batches(s.train_ds, cfg)
            if rank > 0:
                if stop.name:  # rank 0 saves the checkpoint
                    raise Interrupted(stop.name, f"stopped at step {step} of {cfg.steps}")
                continue
            assert log is not None  # rank 0 logs
            if step % 10 == 0 or step == cfg.steps:
                log.write(last)
            if s.val_ds and (step % cfg.val_every == 0 or step == cfg.steps):
                val = validate(s.model, s.val_ds, cfg, loss_fn, device)
                log.write(
                    {"step": step, "split": "val", "val_spp": val_spp, "train_s": elapsed, **val}
                )
                if val["dssim"] < s.best_dssim:
                    s.best_dssim = val["dssim"]
                    best = {**info, "val": val}
                    save_checkpoint(run, s.model, s.optimiser, step, cfg, elapsed, best, BEST)
                if log.tb:
                    log.images(step, *val_images(s.model, s.val_ds, device))
            if step % cfg.checkpoint_every == 0 or step == cfg.steps or stop.name:
                save_checkpoint(run, s.model, s.optimiser, step, cfg, elapsed, info)
            if stop.name:
                raise Interrupted(
                    stop.name, f"stopped at step {step} of {cfg.steps}; checkpoint.pt saved"
                )
    return last
