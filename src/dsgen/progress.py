"""Progress of long work on stderr: a live bar on a terminal, and in a job log (Slurm, Ray, a
pipe) a plain line every few seconds and at the end. Rate and time left count this run's work
only, so a resumed job does not claim the speed of what was done before it."""

from __future__ import annotations

import os
import sys
import time

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

EVERY_S = float(os.environ.get("DSGEN_PROGRESS_SECONDS", 10))
"""Seconds between plain progress lines without a terminal ($DSGEN_PROGRESS_SECONDS)."""


def duration(seconds: float) -> str:
    """'1:02:03' or '4:05' (hours only when there are some)."""
    s = int(round(seconds))
    h, m = divmod(s // 60, 60)
    return f"{h}:{m:02d}:{s % 60:02d}" if h else f"{m}:{s % 60:02d}"


class Bar:
    """One job's progress: `total` units of which `done` were finished before this run."""

    def __init__(
        self,
        label: str,
        total: int,
        unit: str,
        done: int = 0,
        show: bool = True,
        every_s: float | None = None,
        stream=None,
    ):
        self.label, self.total, self.unit = label, total, unit
        self.done = self.start = done
        self.show = show
        self.every_s = EVERY_S if every_s is None else every_s
        self.stream = stream or sys.stderr
        self.info = ""
        self.t0 = self.last = time.perf_counter()
        self.live = self.show and self.stream.isatty()
        self._progress: Progress | None = None

    def __enter__(self) -> Bar:
        if self.live:
            self._progress = Progress(
                TextColumn(f"[bold]{self.label}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn(f"{self.unit}  {{task.fields[status]}}"),
                TimeElapsedColumn(),
                console=Console(file=self.stream),
            )
            self._progress.__enter__()
            self._task = self._progress.add_task(
                self.label, total=self.total, completed=self.done, status=""
            )
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._progress is not None:
            self._progress.__exit__(exc_type, exc, tb)
        elif self.show and self.done > self.start:
            self._line()

    def status(self) -> str:
        """'2.31/s, 0:42 left' from this run's units, then the caller's `info`."""
        elapsed = time.perf_counter() - self.t0
        ran = self.done - self.start
        parts = []
        if ran and elapsed > 0:
            rate = ran / elapsed
            parts.append(f"{rate:.2f}/s")
            parts.append(f"{duration((self.total - self.done) / rate)} left")
        if self.info:
            parts.append(self.info)
        return ", ".join(parts)

    def skip(self, n: int) -> None:
        """`n` units found done already (kept from a stopped run): done, but not this run's
        work, so they count in neither the rate nor the time left."""
        self.done += n
        self.start += n
        if self._progress is not None:
            self._progress.update(self._task, completed=self.done, status=self.status())

    def advance(self, n: int = 1, info: str | None = None) -> None:
        """`n` more units done; `info` (a loss, say) replaces the text shown after the rate."""
        self.done += n
        if info is not None:
            self.info = info
        if self._progress is not None:
            self._progress.update(self._task, completed=self.done, status=self.status())
        elif self.show and time.perf_counter() - self.last >= self.every_s:
            self._line()

    def _line(self) -> None:
        self.last = time.perf_counter()
        elapsed = duration(self.last - self.t0)
        print(
            f"{self.label}: {self.done}/{self.total} {self.unit}, {elapsed} elapsed, "
            f"{self.status()}",
            file=self.stream,
            flush=True,
        )
