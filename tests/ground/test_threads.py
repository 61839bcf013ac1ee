"""Threads chosen from the cores other processes leave free (`threads.py`): an explicit count or
OMP_NUM_THREADS wins, the watch counts other processes and not this one, `using` restores the
caller's count."""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import torch

from dsgen import threads


def _spin(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


@contextmanager
def _busy_child(seconds: float) -> Iterator[None]:
    """A spinning child process for the block, running for 0.3 s before it starts; skipped
    where the machine's own background leaves no core for it."""
    background = threads.others_busy(0.4)
    if threads.cores() - background < 0.8:
        pytest.skip(f"other work uses {background:.1f} of {threads.cores()} cores: no core to add")
    hog = mp.Process(target=_spin, args=(seconds,))
    hog.start()
    try:
        time.sleep(0.3)
        yield
    finally:
        hog.terminate()
        hog.join()


def test_an_explicit_count_or_omp_num_threads_wins(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert threads.choose(5) == threads.Choice(5, "--threads")
    assert threads.choose(0) == threads.Choice(3, "OMP_NUM_THREADS")
    monkeypatch.delenv("OMP_NUM_THREADS")
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "2")
    got = threads.choose(0)
    assert got.threads == max(1, threads.cores() // 2) and "2 local ranks" in got.reason


def test_the_watch_counts_other_processes_not_this_one(monkeypatch):
    """This process spinning is not load; a busy process beside it is about one core more
    than the machine's own background."""
    background = threads.others_busy(0.4)
    watch = threads.Watch()
    _spin(0.4)
    assert watch.others() < background + 0.5
    with _busy_child(3.0):
        busy = threads.others_busy(0.6)
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
        monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
        chosen = threads.choose(0)
    assert background + 0.6 < busy < background + 1.6, (background, busy)
    assert chosen.threads <= max(1, threads.cores() - 1), chosen


def test_using_restores_the_callers_count():
    before = torch.get_num_threads()
    with threads.using(1) as choice:
        assert torch.get_num_threads() == 1 and choice.threads == 1
    assert torch.get_num_threads() == before


def test_refit_follows_the_load_and_leaves_a_set_count_alone(monkeypatch):
    """A count chosen from the load drops as other work arrives and comes back as it leaves;
    a count the user set stays, and a busy machine beside it is said once."""
    if threads.cores() < 2:
        pytest.skip("one core: no count to drop to")
    n, load = threads.cores(), {"busy": 0.0}
    monkeypatch.setattr(threads.Watch, "others", lambda self: load["busy"])
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(n)
        refit = threads.Refit(threads.Choice(n, "quiet", auto=True), every_s=0)
        assert refit() is None and torch.get_num_threads() == n  # still quiet
        load["busy"] = n - 0.8  # other work on all but a core
        said = refit()
        assert torch.get_num_threads() == 1 and refit.choice.threads == 1
        assert said == f"1 CPU threads (other processes use {n - 0.8:.1f} of {n} cores)"
        load["busy"] = 0.1
        assert refit() == f"{n} CPU threads (other processes use 0.1 of {n} cores)"
        assert torch.get_num_threads() == n
        fixed = threads.Refit(threads.Choice(n, "--threads"), every_s=0)
        load["busy"] = 1.5
        warning = fixed()
        assert warning and warning.startswith("warning: other processes use 1.5")
        assert f"{n} threads (--threads)" in warning and "--threads 0" in warning
        assert fixed() is None and torch.get_num_threads() == n  # said once, count kept
        slow = threads.Refit(threads.Choice(n, "quiet", auto=True), every_s=3600)
        assert slow() is None and torch.get_num_threads() == n  # not before its interval
    finally:
        torch.set_num_threads(before)


def test_a_family_watch_counts_this_processs_children_as_its_own():
    """A data-loader worker's work is the job's own: a spinning child is load to a plain watch
    and not to a family one."""
    background = threads.others_busy(0.4)
    with _busy_child(2.0):
        plain, family = threads.Watch(), threads.Watch(family=True)
        time.sleep(0.8)
        seen, own = plain.others(), family.others()
    assert seen > background + 0.6 and own < background + 0.4, (background, seen, own)
