"""Where render tasks run: this process, local worker processes, or a Ray cluster.

Every executor runs the same `TaskRenderer.run_task` on the same deterministic tasks; a shard is
written under a unique temporary name and renamed when complete, so a task that is retried, runs
twice, or dies midway never corrupts or duplicates a shard.
"""

from __future__ import annotations

import os
import signal
import time
import traceback
from collections.abc import Callable, Mapping
from multiprocessing import connection, get_context
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import cast

from dsgen import stopping
from dsgen.pipeline.plan import Job, Task

EXECUTORS = ("local", "ray")


def ready(conns: list[Connection], timeout: float | None = None) -> list[Connection]:
    """`multiprocessing.connection.wait` on pipes: those of `conns` that are ready (typeshed
    types its result as any waitable, not as the ones given)."""
    return cast(list[Connection], connection.wait(conns, timeout))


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
    job: Job, out: str, task: Task, variant: str | None, threads: int, tick: Tick | None = None
) -> tuple[int, float, str, int]:
    """Render one task (a process or Ray worker's entry point): (views rendered, render seconds,
    variant, views kept from a stopped run); `tick` hears of each view as it is done."""
    renderer = local_renderer(job, variant, threads)
    before = renderer.render_seconds
    kept = []
    tick = tick or (lambda views, kept: None)

    def on_kept(n: int) -> None:
        kept.append(n)
        tick(n, True)

    rendered = renderer.run_task(Path(out), task, lambda: tick(1, False), on_kept)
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


GRACE_S = 30.0
"""How long stopped workers get to close their shards' temporaries before they are killed (a
killed one leaves its temporary resumable too; Slurm's default grace before SIGKILL is 30 s)."""


class WorkerError(RuntimeError):
    """A worker process failed or ended without a result: what it said, or its exit code."""


def _worker(conn: Connection, job: Job, out: str, variant, threads: int) -> None:
    """A render process: tasks come on `conn` (None: no more), and each view's tick, then the
    task's result or the exception that ended it, go back. Only this process writes to its
    pipe, so a stop that cuts a message short breaks this pipe alone: a result queue shared by
    all workers (ProcessPoolExecutor's), its lock left held by a worker stopped inside it, once
    hung a stopped render for good."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the driver, which stops us
    stopping.install()
    try:
        while (task := conn.recv()) is not None:
            result = run_task(job, out, task, variant, threads, lambda *t: conn.send(("tick", t)))
            conn.send(("done", result))
    except BaseException as e:  # a stop or a failure: say which, then end
        text = traceback.format_exc()
        try:
            conn.send(("failed", (e, text)))
        except Exception:  # an exception that does not pickle: its words
            conn.send(("failed", (WorkerError(f"{type(e).__name__}: {e}"), text)))


def in_processes(
    job: Job, out: Path, variant, tasks: list[Task], workers: int, threads: int, tick: Tick
) -> tuple[float, set[str]]:
    """Run the tasks in `workers` fresh processes (spawned: no inherited renderer state), each
    given its next task when it finishes one; (render seconds, variants). A worker's exception
    or death, or a stop here, stops them all (`_stop`) and is raised here."""
    ctx = get_context("spawn")
    todo, pool = list(tasks), {}
    seconds, variants = 0.0, set()
    try:
        for _ in range(min(workers, len(todo))):
            conn, theirs = ctx.Pipe()
            process = ctx.Process(
                target=_worker, args=(theirs, job, str(out), variant, threads), daemon=True
            )
            process.start()
            theirs.close()
            conn.send(todo.pop(0))
            pool[conn] = process
        busy = dict(pool)
        while busy:
            for conn in ready(list(busy)):
                kind, value = _receive(conn, busy[conn])
                if kind == "tick":
                    tick(*value)
                    continue
                _, s, v, _ = value
                seconds += s
                variants.add(v)
                if not todo:
                    del busy[conn]
                conn.send(todo.pop(0) if todo else None)
    except BaseException:
        _stop(pool)
        raise
    for conn, process in pool.items():
        process.join()
        conn.close()
    return seconds, variants


def _receive(conn: Connection, process: BaseProcess) -> tuple[str, tuple]:
    """A worker's next message, ("tick", (views, kept)) or ("done", result); its exception,
    its traceback as the cause, where it failed; WorkerError where it died without a word."""
    try:
        kind, value = conn.recv()
    except (EOFError, OSError):
        process.join(5)
        raise WorkerError(
            f"render worker {process.pid} ended without a result (exit code "
            f"{process.exitcode}); finished shards are kept, rerun to go on"
        ) from None
    if kind == "failed":
        error, text = value
        error.__cause__ = WorkerError(f"in render worker {process.pid}:\n{text}")
        raise error
    return kind, value


def _stop(pool: Mapping[Connection, BaseProcess]) -> None:
    """SIGTERM every live worker (each closes its shard's temporary, resumable), then read their
    pipes to the end, so that none blocks on a full one, for up to GRACE_S; kill any left."""
    for process in pool.values():
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + GRACE_S
    open_ = list(pool)
    while open_ and time.monotonic() < deadline:
        for conn in ready(open_, max(0.0, deadline - time.monotonic())):
            try:
                conn.recv()
            except Exception:  # EOF, or a message the stop cut short: this worker is done
                open_.remove(conn)
    for conn, process in pool.items():
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join()
        conn.close()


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
        raise ValueError(
            "--executor ray needs Ray: pip install 'dsgen-deep-shading[ray]'"
        ) from None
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
