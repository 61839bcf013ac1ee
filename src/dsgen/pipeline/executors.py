"""Where render tasks run: this process, local worker processes, or a Ray cluster.

Every executor runs the same `TaskRenderer.run_task` on the same deterministic tasks; a shard is
written under a unique temporary name and renamed when complete, so a task that is retried, runs
twice, or dies midway never corrupts or duplicates a shard.
"""

from __future__ import annotations

import os
import queue
import signal
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path

from dsgen import stopping
from dsgen.pipeline.plan import Job, Task

EXECUTORS = ("local", "ray")

Tick = Callable[[int, bool], None]
"""Called with a number of views just finished, and whether they were kept from a stopped
run's temporary rather than rendered."""

_renderer = None


def local_renderer(job: Job, variant: str | None, threads: int):
    """This process's TaskRenderer for the job (one per process, reused across its tasks)."""
    global _renderer
    if _renderer is None or _renderer.job.cfg != job.cfg:
        from dsgen import backend

        stopping.install()  # a worker stops cleanly on SIGTERM, as the driver does

        backend.variant(variant)  # before any renderer module is imported
        backend.set_threads(threads)
        from dsgen.pipeline.worker import TaskRenderer

        _renderer = TaskRenderer(job, variant)
    return _renderer


def run_task(
    job: Job, out: str, task: Task, variant: str | None, threads: int, ticks=None
) -> tuple[int, float, str]:
    """Render one task (a process or Ray worker's entry point): (views rendered, render seconds,
    variant, views kept from a stopped run)."""
    renderer = local_renderer(job, variant, threads)
    before = renderer.render_seconds
    kept = []

    def on_kept(n: int) -> None:
        kept.append(n)
        if ticks is not None:
            ticks.put((n, True))

    on_view = (lambda: ticks.put((1, False))) if ticks is not None else lambda: None
    rendered = renderer.run_task(Path(out), task, on_view, on_kept)
    return rendered, renderer.render_seconds - before, renderer.variant, sum(kept)


def in_process(
    job: Job, out: Path, variant, tasks: list[Task], threads: int, tick: Tick
) -> tuple[float, set[str]]:
    """Run the tasks one after another here; (render seconds, variants)."""
    renderer = local_renderer(job, variant, threads)
    before = renderer.render_seconds
    for task in tasks:
        renderer.run_task(out, task, lambda: tick(1, False), lambda n: tick(n, True))
    return renderer.render_seconds - before, {renderer.variant}


_ticks = None


def _set_ticks(ticks) -> None:
    """Worker initialiser: the queue that views done are reported on."""
    global _ticks
    _ticks = ticks


def _pool_task(job: Job, out: str, task: Task, variant: str | None, threads: int):
    return run_task(job, out, task, variant, threads, _ticks)


def in_processes(
    job: Job, out: Path, variant, tasks: list[Task], workers: int, threads: int, tick: Tick
) -> tuple[float, set[str]]:
    """Run the tasks in `workers` fresh processes (spawned: no inherited renderer state)."""
    ctx = get_context("spawn")
    ticks = ctx.Queue()
    seconds, variants = 0.0, set()
    with ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_set_ticks, initargs=(ticks,)
    ) as pool:
        pending = {pool.submit(_pool_task, job, str(out), t, variant, threads) for t in tasks}
        try:
            while pending:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                _drain(ticks, tick)
                for f in done:
                    _, s, v, _ = f.result()  # a worker's exception (or death) stops the render
                    seconds += s
                    variants.add(v)
        except BaseException:  # stopped (or failed): the workers stop too, keeping their work
            for f in pending:
                f.cancel()
            for process in list(getattr(pool, "_processes", {}).values()):
                if process.is_alive():
                    os.kill(process.pid, signal.SIGTERM)
            raise
        _drain(ticks, tick)
    return seconds, variants


def _drain(ticks, tick: Tick) -> None:
    while True:
        try:
            tick(*ticks.get_nowait())
        except queue.Empty:
            return


def on_ray(
    job: Job, out: Path, variant, tasks: list[Task], address: str | None, tick: Tick
) -> tuple[float, set[str]]:
    """One Ray task per shard task (GPU tasks ask for a GPU), retried on worker failure."""
    seconds, variants = 0.0, set()

    def done(result: tuple[int, float, str, int]) -> None:
        nonlocal seconds
        views, s, v, kept = result
        tick(kept, True)
        tick(views, False)
        seconds += s
        variants.add(v)

    gpus = 1 if variant == "cuda_ad_rgb" else 0
    calls = [(job, str(out), t, variant, 1) for t in tasks]
    ray_map(run_task, calls, done, address, gpus)
    return seconds, variants


def ray_map(
    fn: Callable, calls: list[tuple], done: Callable, address: str | None, gpus: int = 0
) -> None:
    """Run fn(*args) for every args of `calls` as Ray tasks (one CPU, `gpus` GPUs, retried three
    times on failure), calling `done` with each result as it arrives: the one Ray driver loop."""
    try:
        import ray
    except ImportError:
        raise ValueError("--executor ray needs Ray: pip install 'dsgen[ray]'") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, log_to_driver=False)
        # ray.init replaces the SIGTERM handler with one that exits (code 15, a stack dump, no
        # resume line): SIGTERM stops a Ray render as it stops a local one.
        stopping.install()
    remote = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=3, retry_exceptions=True)(fn)
    pending = [remote.remote(*args) for args in calls]
    try:
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            done(ray.get(finished[0]))
    except BaseException:
        # Stopped or failed: the tasks end with the Ray session this call began, and what they
        # wrote stays in their temporaries for the rerun. Cancelling them instead crashed Ray
        # now and then (exit code 1, "Tried to complete task that was not pending": a race in
        # Ray between a cancel and a task's reply), and without either they ran on to the end.
        if started:
            ray.shutdown()
        raise


def threads_per_worker(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(workers, 1))
