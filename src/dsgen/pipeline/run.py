"""A whole render: plan the tasks, run those not yet complete, write the manifest."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dsgen.pipeline.plan import MARKER, Job, RenderConfig, Task, check_config, resolve, runner
from dsgen.progress import Bar
from dsgen.scene.recipe import load
from dsgen.storage import manifest
from dsgen.storage.manifest import Manifest
from dsgen.storage.shards import salvage


@dataclass(frozen=True)
class RenderReport:
    """What one `render_dataset` call did."""

    manifest: Manifest | None
    """None for a slice (`finalize` writes it once every slice is done)."""
    views: int
    """Views rendered by this call (complete shards and views kept from a stopped run's
    temporaries not counted)."""
    wall_s: float
    mitsuba_s: float
    """Seconds in the render-side calls (probe rays, attribute pass, reference), all workers."""


def input_files(params: Any) -> dict[str, dict]:
    """Path and sha256 of every file an effect parameter names (the environment map)."""
    from dsgen.scene import envmaps
    from dsgen.storage.shards import sha256

    files = {}
    envmap = getattr(params, "envmap", None)
    if envmap is not None:
        path = envmaps.resolve(envmap).resolve()
        files["envmap"] = {"path": str(path), "sha256": sha256(path)}
    return files


def recorded(out: Path, job: Job) -> dict[str, str]:
    """The sha256 that an existing dataset.json recorded per shard (none: {}), after refusing
    one that lists shards this render's tasks do not make (augmented in place, merged into):
    rewriting it would drop them."""
    path = out / manifest.MANIFEST
    if not path.is_file():
        return {}
    meta = manifest.read(out, strict=False, any_format=True)
    own = {t.shard for t in job.tasks}
    foreign = sorted(e.path for e in meta.shards if e.path not in own)
    if foreign:
        raise ValueError(
            f"'{path}' lists {len(foreign)} shards this render does not make ({foreign[0]}, "
            "...: augmented or merged into); rendering would drop them from it; expected a "
            "render's own folder"
        )
    return {e.path: e.sha256 for e in meta.shards}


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
    cfg: RenderConfig | Job,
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
    start = time.perf_counter()
    out = Path(out)
    job = resolve(cfg)
    writer = runner(out, job.cfg)
    writer.claim()  # a merged, ingested or foreign folder is never written into
    recorded(out, job)  # for its refusal only, before any work; finalize uses the hashes
    check_executor(executor, workers)
    workers = workers or 1
    mine = select(tasks or list(job.tasks), task_index, num_tasks)
    todo = [t for t in mine if not (out / t.shard).exists()]
    load_needed(job, todo, variant, executor, workers)
    writer.start()
    total = sum(t.count for t in mine)
    done = total - sum(t.count for t in todo)
    label = f"{job.cfg.effect} -> {out}"

    def how_far() -> str:
        return progress_line(out, mine)

    with writer.running(total, "views", done, show_progress, how_far, label) as bar:
        seconds, variants, rendered = dispatch(
            job, out, variant, todo, bar, executor, address, workers
        )
    meta = None if task_index is not None else finalize(job, out, variants)
    return RenderReport(meta, rendered, time.perf_counter() - start, seconds)


def progress_line(out: Path, tasks: list[Task]) -> str:
    """How far a stopped render got: views done (complete shards and the samples its
    temporaries keep for a rerun) and shards complete."""
    complete = [t for t in tasks if (out / t.shard).exists()]
    kept = 0
    for t in tasks:
        if t not in complete:
            shard = out / t.shard
            tmps = shard.parent.glob(f"{shard.name}.*.tmp")  # this run's own, too
            whole = [sum(len(m) == 3 for _, m in salvage(tmp)) for tmp in tmps]
            kept += max(whole, default=0)
    views = sum(t.count for t in complete) + kept
    total = sum(t.count for t in tasks)
    return f"{views} of {total} views done, {len(complete)} of {len(tasks)} shards complete"


def check_executor(executor: str, workers: int | None) -> None:
    """Refuse an unknown executor or a worker count below one."""
    from dsgen.pipeline import executors

    if executor not in executors.EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; known: {', '.join(executors.EXECUTORS)}")
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")


def load_needed(job: Job, todo: list[Task], variant, executor: str, workers: int) -> None:
    """Load (and so check) every scene still to render before anything is written; rendering in
    this process, the renderer keeps them, elsewhere the workers load them again."""
    from dsgen.pipeline import executors

    needed = {t.scene for t in todo}
    if executor == "local" and workers == 1:
        executors.local_renderer(job, variant, 0).load_scenes(needed)
    else:
        for name in needed:
            load(job.recipes[name])


def dispatch(
    job: Job,
    out: Path,
    variant,
    todo: list[Task],
    bar: Bar,
    executor: str,
    address: str | None,
    workers: int,
) -> tuple[float, set[str], int]:
    """Run the tasks still to do on the executor, advancing `bar`; (render seconds, variants,
    views rendered)."""
    from dsgen.pipeline import executors

    rendered = [0]

    def tick(views: int, kept: bool = False) -> None:
        (bar.skip if kept else bar.advance)(views)
        rendered[0] += 0 if kept else views

    if executor == "ray":
        seconds, variants = executors.on_ray(job, out, variant, todo, address, tick)
    elif workers == 1:  # this process keeps its own thread count (--threads)
        seconds, variants = executors.in_process(job, out, variant, todo, 0, tick)
    else:
        threads = executors.threads_per_worker(workers)
        seconds, variants = executors.in_processes(job, out, variant, todo, workers, threads, tick)
    return seconds, variants, rendered[0]


def finalize(cfg: RenderConfig | Job, out: Path, variants: set[str] | None = None) -> Manifest:
    """Write dataset.json from the shards present (listing missing ones) after checking that
    `cfg` is the render of `out`; drop temporaries whose writers are gone (those of renders still
    running stay)."""
    from importlib.metadata import version

    from dsgen import __version__, backend

    out = Path(out)
    job = resolve(cfg)
    if not (out / MARKER).is_file():
        raise ValueError(f"'{out}' holds no render (no {MARKER}); nothing to finalize")
    check_config(out, job.cfg)
    hashes = recorded(out, job)
    variant = ", ".join(sorted(variants)) if variants else backend.variant()
    shards = {t.shard: t.count for t in job.tasks}
    done = [rel for rel in shards if (out / rel).exists()]
    return runner(out, job.cfg).finish(
        lambda: manifest.write(
            out,
            config=job.cfg.to_json(),
            attributes=list(job.stored),
            reference=job.reference,
            scenes=job.scenes_by_split(),
            shards=shards,
            versions={"dsgen": __version__, "mitsuba": version("mitsuba"), "variant": variant},
            files=input_files(job.cfg.params),
            noise=manifest.relative_noise(out, done) if job.cfg.noise else None,
            recorded=hashes,
        )
    )
