"""Training a Deep Shader on dsgen shards (paper Sec. 4.2): DSSIM loss, ADADELTA, no renderer.

Steps: (1) resolve the config and save it in the run folder, (2) build the network from the
effect's Table 1 row, (3) stream examples from the shards, (4) train with checkpoints, validation
and logs, resuming from the last checkpoint when asked.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch.utils.data import DataLoader

from dsgen import heap, threads
from dsgen.effects import get_effect
from dsgen.learn.config import (
    CONTINUATION,
    TrainConfig,
    pick_device,
)
from dsgen.learn.loader import ShardDataset, input_statistics
from dsgen.learn.losses import dssim, get_loss
from dsgen.learn.model import DeepShader, parameter_count
from dsgen.learn.runs import (
    BEST,
    CONFIG,
    LAST,
    Log,
    build,
    check_effect,
    load_checkpoint,
    load_weights,
    read_config,
    resolved,
    run_info,
    save_checkpoint,
    stored,
)
from dsgen.progress import Bar
from dsgen.stopping import Interrupted, Requests
from dsgen.storage import manifest
from dsgen.storage.shards import atomic_write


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


def precision_choice(precision: str, device: torch.device) -> tuple[str, str]:
    """The precision a --precision runs at on a device, and why: 'auto' is fp16 on CUDA, bf16 on
    CPUs with native bfloat16 (faster there, the same SSIM: docs/training.md), else fp32."""
    if precision != "auto":
        return precision, "--precision"
    if device.type == "cuda":
        return "fp16", "--precision auto on CUDA"
    if cpu_has_bf16():
        return "bf16", "--precision auto: this CPU has BF16"
    return "fp32", "--precision auto: this CPU has no BF16"


AUTOCAST: dict[str, torch.dtype | None] = {
    "fp32": None,
    "bf16": torch.bfloat16,
    "fp16": torch.float16,
}
"""The autocast dtype of each precision; None: full fp32."""


def _optimiser(cfg: TrainConfig, params):
    lr = resolved(cfg.lr, "lr")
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

    world = int(os.environ.get("WORLD_SIZE", 1))
    if world > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return (torch.distributed.get_rank(), world) if world > 1 else (0, 1)


def open_run(cfg: TrainConfig, resume: bool) -> tuple[TrainConfig, manifest.Manifest]:
    """The resolved config of a run (its saved recipe when resuming) and the data set's
    manifest, read once; every check before anything is written."""
    run = Path(cfg.out)
    if run.exists() and not run.is_dir():
        raise ValueError(f"--out '{run}' is a file; expected a folder")
    saved = run / CONFIG
    if saved.exists() and not resume:
        raise ValueError(f"'{run}' holds a run already; pass --resume or choose another --out")
    if saved.exists():
        old = read_config(run)
        cfg = resumed(cfg, old)
        if cfg.threads == 0:  # a set count stays set: the same floats as uninterrupted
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
    cfg: TrainConfig,
    meta: manifest.Manifest,
    resume: bool,
    device: torch.device,
    world: int,
    rank: int,
) -> Session:
    """The network, optimiser and data of a run: from its checkpoint when resuming, else new
    (input statistics from the data set)."""
    run = Path(cfg.out)
    torch.manual_seed(cfg.seed)
    model = build(cfg, get_effect(meta.effect).layout)
    # 1.7-2x faster convolutions on CPU; Module.to's overloads lack memory_format (torch has it)
    model.to(device, memory_format=torch.channels_last)  # type: ignore[call-overload]
    optimiser = _optimiser(cfg, model.parameters())
    step, before_s = 0, 0.0
    if resume and (run / LAST).exists():
        state = load_checkpoint(run, device)
        check_effect(state, meta.effect, run)
        load_weights(model, state["model"])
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
        cfg.seed,
        crop=cfg.crop,
        cache_mb=cfg.cache_mb,
        meta=meta,
        start=step,
    )
    has_val = rank == 0 and bool(meta.split_shards("val"))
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
    heap.keep_freed_memory()  # 1.2x to 1.3x the steps/s on CPU: bench/results/heap.md
    with threads.using(cfg.threads) as choice:
        return _train(cfg, meta, resume, show_progress, choice)


def _train(
    cfg: TrainConfig,
    meta: manifest.Manifest,
    resume: bool,
    show_progress: bool,
    choice: threads.Choice,
) -> dict:
    device = pick_device(cfg.device)
    rank, world = distributed(device)
    if device.type == "cuda" and world > 1:
        device = torch.device("cuda", rank % torch.cuda.device_count())
    session = restore(cfg, meta, resume, device, world, rank)
    val_spp, test_spp = meta.spp["val"], meta.spp["test"]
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
    precision, why = precision_choice(cfg.precision, device)
    if rank == 0:
        run.mkdir(parents=True, exist_ok=True)
        saved = {**stored(cfg, run), **run_info(meta)}
        atomic_write(run / CONFIG, json.dumps(saved, indent=2))
        if device.type == "cpu":  # said once the run folder is there: errors stay one line
            print(f"train: {choice.threads} CPU threads ({choice.reason})", file=sys.stderr)
        print(f"train: {precision} ({why})", file=sys.stderr)
    log = Log(run, session.step) if rank == 0 else None
    refit = threads.Refit(choice) if device.type == "cpu" and world == 1 else None
    info = run_info(meta)
    try:
        last = loop(cfg, session, device, precision, rank, log, val_spp, info, show_progress, refit)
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
    precision: str,
    rank: int,
    log: Log | None,
    val_spp: int,
    info: dict,
    show_progress: bool,
    refit: threads.Refit | None = None,
) -> dict:
    """Optimiser steps up to `cfg.steps`, with logs, validation and checkpoints on rank 0, the
    CPU thread count kept fitting the load (`refit`), at `precision` (a key of AUTOCAST), which
    every train row records; the last metrics."""
    run = Path(cfg.out)
    amp = AUTOCAST[precision]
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
            said = refit() if refit else None
            if said:
                print(f"train: {said} from step {step}", file=sys.stderr, flush=True)
            elapsed = s.before_s + time.perf_counter() - t0
            last = {
                "step": step,
                "split": "train",
                "loss": loss.item(),
                "samples_per_s": rate,
                "lr": s.optimiser.param_groups[0]["lr"],
                "train_s": elapsed,
                "precision": precision,
                **({"threads": torch.get_num_threads()} if device.type == "cpu" else {}),
            }
            if step % cfg.checkpoint_every == 0:
                # The stream restarts from (seed, step) at every checkpoint, as a resumed run
                # starts it, so a run killed and resumed trains on the same batches.
                s.train_ds.start = step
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
