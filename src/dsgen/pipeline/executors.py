"""Where render tasks run: this process, local worker processes, or a Ray cluster.

Every executor runs the same `TaskRenderer.run_task` on the same deterministic tasks; a shard is
written under a unique temporary name and renamed when complete, so a task that is retried, runs
twice, or dies midway never corrupts or duplicates a shard.
"""

from __future__ import annotations

import os
import queue
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path

from dsgen.pipeline.plan import RenderConfig, Task

EXECUTORS = ("local", "ray")

Tick = Callable[[int], None]
"""Called with a number of views just finished."""

_renderer = None


def _worker_renderer(cfg_json: dict, variant: str | None, threads: int):
    """This process's TaskRenderer for the config (one per process, reused across its tasks)."""
    global _renderer
    if _renderer is None or _renderer.cfg.to_json() != cfg_json:
        from dsgen import backend

        backend.variant(variant)  # before any renderer module is imported
        backend.set_threads(threads)
        from dsgen.pipeline.worker import TaskRenderer

        _renderer = TaskRenderer(RenderConfig.from_json(cfg_json), variant)
    return _renderer


def run_task(
    cfg_json: dict, out: str, task: dict, variant: str | None, threads: int, ticks=None
) -> tuple[int, float, str]:
    """Render one task (a process or Ray worker's entry point): (views, render seconds, variant)."""
    renderer = _worker_renderer(cfg_json, variant, threads)
    before = renderer.render_seconds
    task = Task(**task)
    renderer.run_task(
        Path(out), task, (lambda: ticks.put(1)) if ticks is not None else lambda: None
    )
    return task.count, renderer.render_seconds - before, renderer.variant


def local_renderer(cfg: RenderConfig, variant: str | None, threads: int):
    """The TaskRenderer this process uses for `cfg` (created once)."""
    return _worker_renderer(cfg.to_json(), variant, threads)


def in_process(
    cfg: RenderConfig, out: Path, variant, tasks: list[Task], threads: int, tick: Tick
) -> tuple[float, set[str]]:
    """Run the tasks one after another here; (render seconds, variants)."""
    renderer = local_renderer(cfg, variant, threads)
    before = renderer.render_seconds
    for task in tasks:
        renderer.run_task(out, task, lambda: tick(1))
    return renderer.render_seconds - before, {renderer.variant}


_ticks = None


def _set_ticks(ticks) -> None:
    """Worker initialiser: the queue that views done are reported on."""
    global _ticks
    _ticks = ticks


def _pool_task(cfg_json: dict, out: str, task: dict, variant: str | None, threads: int):
    return run_task(cfg_json, out, task, variant, threads, _ticks)


def in_processes(
    cfg: RenderConfig, out: Path, variant, tasks: list[Task], workers: int, threads: int, tick: Tick
) -> tuple[float, set[str]]:
    """Run the tasks in `workers` fresh processes (spawned: no inherited renderer state)."""
    ctx = get_context("spawn")
    ticks = ctx.Queue()
    seconds, variants = 0.0, set()
    with ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_set_ticks, initargs=(ticks,)
    ) as pool:
        pending = {
            pool.submit(_pool_task, cfg.to_json(), str(out), asdict(t), variant, threads)
            for t in tasks
        }
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            _drain(ticks, tick)
            for f in done:
                _, s, v = f.result()  # a worker's exception (or death) stops the render here
                seconds += s
                variants.add(v)
        _drain(ticks, tick)
    return seconds, variants


def _drain(ticks, tick: Tick) -> None:
    while True:
        try:
            tick(ticks.get_nowait())
        except queue.Empty:
            return


def on_ray(
    cfg: RenderConfig, out: Path, variant, tasks: list[Task], address: str | None, tick: Tick
) -> tuple[float, set[str]]:
    """One Ray task per shard task (GPU tasks ask for a GPU), retried on worker failure."""
    try:
        import ray
    except ImportError:
        raise ValueError("--executor ray needs Ray: pip install 'dsgen[ray]'") from None
    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False)
    gpu = 1 if variant == "cuda_ad_rgb" else 0
    remote = ray.remote(num_cpus=1, num_gpus=gpu, max_retries=3, retry_exceptions=True)(run_task)
    refs = {remote.remote(cfg.to_json(), str(out), asdict(t), variant, 1): t for t in tasks}
    seconds, variants = 0.0, set()
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        views, s, v = ray.get(done[0])
        tick(views)
        seconds += s
        variants.add(v)
    return seconds, variants


def default_workers() -> int:
    """Worker processes when --workers is not given: one (see the README's measurements)."""
    return 1


def threads_per_worker(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(workers, 1))
