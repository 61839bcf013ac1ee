"""Threads chosen from the cores other processes leave free (`threads.py`): an explicit count or
OMP_NUM_THREADS wins, the watch counts other processes and not this one, `using` restores the
caller's count."""

from __future__ import annotations

import multiprocessing as mp
import time

import pytest
import torch

from dsgen import threads


def _spin(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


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
    if threads.cores() - background < 0.8:
        pytest.skip(f"other work uses {background:.1f} of {threads.cores()} cores: no core to add")
    hog = mp.Process(target=_spin, args=(3.0,))
    hog.start()
    try:
        time.sleep(0.3)
        busy = threads.others_busy(0.6)
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
        monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
        chosen = threads.choose(0)
    finally:
        hog.terminate()
        hog.join()
    assert background + 0.6 < busy < background + 1.6, (background, busy)
    assert chosen.threads <= max(1, threads.cores() - 1), chosen


def test_using_restores_the_callers_count():
    before = torch.get_num_threads()
    with threads.using(1) as choice:
        assert torch.get_num_threads() == 1 and choice.threads == 1
    assert torch.get_num_threads() == before
