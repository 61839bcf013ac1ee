"""A whole render: plan the tasks, run those not yet complete, write the manifest."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from dsgen.pipeline.plan import RenderConfig, Task, check_config, plan, resolve_scenes, save_config
from dsgen.scene.recipe import load
from dsgen.storage import manifest
from dsgen.storage.shards import remove_stale


@dataclass(frozen=True)
class RenderReport:
    """What one `render_dataset` call did."""

    manifest: dict
    views: int
    """Views rendered by this call (skipped shards not counted)."""
    wall_s: float
    mitsuba_s: float
    """Seconds in the render-side calls (probe rays, attribute pass, reference), all workers."""


def input_files(params: dict) -> dict[str, dict]:
    """Path and sha256 of every file an effect parameter names (the environment map)."""
    from dsgen.scene import envmaps
    from dsgen.storage.shards import sha256

    files = {}
    if "envmap" in params:
        path = envmaps.resolve(params["envmap"]).resolve()
        files["envmap"] = {"path": str(path), "sha256": sha256(path)}
    return files


def check_out(out: Path) -> None:
    """Refuse an output path that exists and is not a folder."""
    if out.exists() and not out.is_dir():
        raise ValueError(
            f"--out '{out}' is a file; expected a folder (new or a data set to resume)"
        )


def select(tasks: list[Task], task_index: int | None, num_tasks: int | None) -> list[Task]:
    """Slice `task_index` of `num_tasks` (every num_tasks-th task), or all tasks."""
    if task_index is None and num_tasks is None:
        return tasks
    if task_index is None or num_tasks is None or not 0 <= task_index < num_tasks:
        raise ValueError(
            f"--task-index must be in [0, --num-tasks), got {task_index} of {num_tasks}"
        )
    return tasks[task_index::num_tasks]


def render_dataset(
    cfg: RenderConfig,
    out: Path,
    variant: str | None = None,
    show_progress: bool = True,
    tasks: list[Task] | None = None,
    workers: int | None = None,
    executor: str = "local",
    address: str | None = None,
    task_index: int | None = None,
    num_tasks: int | None = None,
) -> RenderReport:
    """Render the tasks of `cfg` (or a slice) into `out`, skipping complete shards; a full run
    writes dataset.json, a slice leaves that to `finalize` once every slice is done."""
    from dsgen.pipeline import executors

    start = time.perf_counter()
    out = Path(out)
    check_out(out)
    cfg = cfg.resolved()
    if executor not in executors.EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; known: {', '.join(executors.EXECUTORS)}")
    workers = executors.default_workers() if workers is None else workers
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    recipes = resolve_scenes(cfg.scenes)
    all_tasks = plan(cfg, recipes)
    mine = select(tasks or all_tasks, task_index, num_tasks)
    todo = [t for t in mine if not (out / t.shard).exists()]
    # Every scene to render loads (and so is checked) before anything is written; rendering
    # here, the renderer keeps them, elsewhere the workers load them again.
    needed = {t.scene for t in todo}
    if executor == "local" and workers == 1:
        threads = 0  # this process keeps its own thread count (--threads)
        executors.local_renderer(cfg, variant, threads).load_scenes(needed)
    else:
        for r in recipes:
            if r.name in needed:
                load(r)
    save_config(out, cfg)
    total = sum(t.count for t in mine)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("views  {task.fields[rate]}"),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
        disable=not show_progress,
    ) as progress:
        bar = progress.add_task(f"{cfg.effect} -> {out}", total=total, rate="")
        progress.update(bar, completed=total - sum(t.count for t in todo))

        def tick(views: int) -> None:
            progress.advance(bar, views)
            speed = progress.tasks[0].speed
            progress.update(bar, rate=f"{speed:.2f}/s" if speed else "")

        if executor == "ray":
            seconds, variants = executors.on_ray(cfg, out, variant, todo, address, tick)
        elif workers == 1:
            seconds, variants = executors.in_process(cfg, out, variant, todo, threads, tick)
        else:
            threads = executors.threads_per_worker(workers)
            seconds, variants = executors.in_processes(
                cfg, out, variant, todo, workers, threads, tick
            )
    sliced = task_index is not None
    meta = {} if sliced else finalize(cfg, out, variants)
    return RenderReport(meta, sum(t.count for t in todo), time.perf_counter() - start, seconds)


def finalize(cfg: RenderConfig, out: Path, variants: set[str] | None = None) -> dict:
    """Write dataset.json from the shards present (listing missing ones) after checking that
    `cfg` is the render of `out`; drop temporaries whose writers are gone (those of renders still
    running stay)."""
    from importlib.metadata import version

    from dsgen import __version__, backend
    from dsgen.effects import get_effect
    from dsgen.schema import REFERENCES

    out = Path(out)
    cfg = cfg.resolved()
    if not (out / "render.json").is_file():
        raise ValueError(f"'{out}' holds no render (no render.json); nothing to finalize")
    check_config(out, cfg)
    recipes = resolve_scenes(cfg.scenes)
    remove_stale(out)
    spec = get_effect(cfg.effect)
    splits = {}
    for r in recipes:
        for split in ("test",) if r.split == "test" else ("train", "val"):
            splits.setdefault(split, []).append(r.name)
    variant = ", ".join(sorted(variants)) if variants else backend.variant()
    return manifest.write(
        out,
        config=cfg.to_json(),
        attributes=spec.stored(cfg.attributes),
        reference=REFERENCES[spec.reference],
        scenes=splits,
        shards={t.shard: t.count for t in plan(cfg, recipes)},
        versions={"dsgen": __version__, "mitsuba": version("mitsuba"), "variant": variant},
        files=input_files(cfg.params),
    )
