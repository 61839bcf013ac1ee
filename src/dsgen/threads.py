"""CPU threads that fit the machine: torch's intra-op threads chosen from the cores other
processes leave free, so that training and timing keep their speed beside other work.

Torch's default (one thread per core) collapses when other processes use the cores: its threads
wait for each other at every operation while the scheduler runs someone else. On the 2-core
machine a training step ran 4x slower beside two busy processes at 2 threads, 1.5 to 2.5x faster
at 1 thread than at 2 (bench/results/threads.md). Load also comes and goes during a long run (a
render started beside a training slowed its steps 7x), so training re-chooses as it goes
(`Refit`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch

WINDOW_S = 0.2
"""How long the load of other processes is watched before choosing."""
REFIT_S = 10.0
"""Seconds of load watched between re-choices during long work."""
BUSY = 0.25
"""Cores' worth of other processes' work above which the machine counts as busy."""


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _busy_jiffies() -> int | None:
    """Clock ticks the cores of this process's affinity have spent working since boot (Linux
    /proc/stat; None elsewhere)."""
    stat = Path("/proc/stat")
    if not stat.is_file():
        return None
    mine = {f"cpu{c}" for c in os.sched_getaffinity(0)}
    total = 0
    for line in stat.read_text().splitlines():
        name, *fields = line.split()
        if name in mine:
            ticks = [int(f) for f in fields[:8]]
            total += sum(ticks) - ticks[3] - ticks[4]  # all but idle and iowait
    return total


class Watch:
    """Cores' worth of CPU time that processes other than this one spent since it started;
    with `family`, this process's children, live or ended (its data-loader workers, restarted
    at every checkpoint), are not others."""

    def __init__(self, family: bool = False) -> None:
        self.family = family
        self._t, self._busy, self._own = time.monotonic(), _busy_jiffies(), self._own_s()

    def _own_s(self) -> float:
        t = os.times()
        if not self.family:
            return t.user + t.system
        return t.user + t.system + t.children_user + t.children_system + _children_s()

    def elapsed(self) -> float:
        return time.monotonic() - self._t

    def others(self) -> float:
        busy = _busy_jiffies()
        if busy is None or self._busy is None:
            return 0.0
        wall = max(self.elapsed(), 1e-3)
        all_s = (busy - self._busy) / os.sysconf("SC_CLK_TCK")
        return max(0.0, (all_s - (self._own_s() - self._own)) / wall)


def _children_s() -> float:
    """CPU seconds of this process's live child processes (Linux /proc; 0 elsewhere)."""
    me, ticks = str(os.getpid()), 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        if fields[1] == me:  # after the name: state, ppid, ..., utime and stime at 11, 12
            ticks += int(fields[11]) + int(fields[12])
    return ticks / os.sysconf("SC_CLK_TCK")


def others_busy(window_s: float = WINDOW_S) -> float:
    """Cores' worth of work other processes did over the next `window_s` seconds."""
    watch = Watch()
    time.sleep(window_s)
    return watch.others()


@dataclass(frozen=True)
class Choice:
    """A thread count and why."""

    threads: int
    reason: str
    auto: bool = False
    """Chosen from the load (so it may be chosen again as the load changes)."""


def fit(busy: float, n: int) -> int:
    """The cores of `n` that `busy` cores' worth of other work leaves free, at least one."""
    return max(1, min(n, round(n - busy)))


def choose(requested: int = 0) -> Choice:
    """`requested` threads if > 0; else OMP_NUM_THREADS if set; else one per local rank's share
    of the cores under torchrun; else the cores other processes leave free (at least one)."""
    n = cores()
    if requested > 0:
        return Choice(requested, "--threads")
    env = os.environ.get("OMP_NUM_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return Choice(int(env), "OMP_NUM_THREADS")
    ranks = int(os.environ.get("LOCAL_WORLD_SIZE", "1") or 1)
    if ranks > 1:
        return Choice(max(1, n // ranks), f"{n} cores shared by {ranks} local ranks")
    return from_load(others_busy(), n)


def from_load(busy: float, n: int) -> Choice:
    """The choice `busy` cores' worth of other work leaves on `n` cores, and why."""
    return Choice(fit(busy, n), f"other processes use {busy:.1f} of {n} cores", True)


class Refit:
    """Keeps a count chosen from the load fitting it during long work: at most every `every_s`
    seconds, the cores other processes left free over that time become torch's thread count.
    A count the user set stays, and a machine turning busy beside it is said once."""

    def __init__(self, choice: Choice, every_s: float | None = None) -> None:
        self.choice, self.every_s = choice, REFIT_S if every_s is None else every_s
        self._watch, self._warned = Watch(family=True), False

    def __call__(self) -> str | None:
        """What to tell the user when the count changed (or the warning), else None."""
        if self._watch.elapsed() < self.every_s:
            return None
        busy, n, self._watch = self._watch.others(), cores(), Watch(family=True)
        if not self.choice.auto:
            if self._warned or busy <= BUSY:
                return None
            self._warned = True
            return (
                f"warning: other processes use {busy:.1f} of {n} cores beside "
                f"{self.choice.threads} threads ({self.choice.reason}); steps may run several "
                "times slower (--threads 0 fits the count to the load as it changes)"
            )
        choice = from_load(busy, n)
        if choice.threads == self.choice.threads:
            return None
        torch.set_num_threads(choice.threads)
        self.choice = choice
        return f"{choice.threads} CPU threads ({choice.reason})"


@contextmanager
def using(requested: int) -> Iterator[Choice]:
    """Torch runs at the chosen thread count inside the block, the caller's count restored
    after; yields the choice (for the caller to say and record)."""
    choice = choose(requested)
    before = torch.get_num_threads()
    torch.set_num_threads(choice.threads)
    try:
        yield choice
    finally:
        torch.set_num_threads(before)
