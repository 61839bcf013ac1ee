"""Progress on stderr: plain lines in a job log, rate and time left from this run's work only."""

from __future__ import annotations

import io
import os
import subprocess
import sys

import pytest

from dsgen import progress
from dsgen.progress import Bar


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_a_resumed_job_counts_its_own_rate_and_time_left(monkeypatch):
    """4 of 10 views done before this run, then one view a second: the rate is 1/s (not the
    10/6 s a bar counting earlier work would claim) and the time left is what remains."""
    clock = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", clock)
    out = io.StringIO()
    with Bar("ao -> data", 10, "views", done=4, every_s=0, stream=out) as bar:
        for _ in range(6):
            clock.t += 1
            bar.advance()
    lines = out.getvalue().splitlines()
    assert lines[0] == "ao -> data: 5/10 views, 0:01 elapsed, 1.00/s, 0:05 left"
    assert lines[2] == "ao -> data: 7/10 views, 0:03 elapsed, 1.00/s, 0:03 left"
    assert lines[-1].startswith("ao -> data: 10/10 views, 0:06 elapsed, 1.00/s, 0:00 left")


def test_lines_come_every_few_seconds_and_at_the_end(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", clock)
    out = io.StringIO()
    with Bar("train", 100, "steps", every_s=10, stream=out) as bar:
        for _ in range(100):
            clock.t += 0.5
            bar.advance(info="loss 0.1234")
    lines = out.getvalue().splitlines()
    assert len(lines) == 5 + 1  # at 10, 20, 30, 40, 50 s, and the last
    assert lines[-1] == "train: 100/100 steps, 0:50 elapsed, 2.00/s, 0:00 left, loss 0.1234"


def test_hidden_or_idle_bars_print_nothing():
    out = io.StringIO()
    with Bar("x", 3, "views", show=False, every_s=0, stream=out) as bar:
        bar.advance(3)
    with Bar("y", 3, "views", done=3, every_s=0, stream=out):
        pass
    assert out.getvalue() == ""


@pytest.mark.heavy
def test_a_render_in_a_job_log_reports_on_stderr(tmp_path):
    """Without a terminal, progress lines go to stderr while they happen; stdout holds only the
    result."""
    env = {**os.environ, "DSGEN_PROGRESS_SECONDS": "0"}
    cmd = [sys.executable, "-m", "dsgen", "render", "--effect", "ao", "--scenes", "courtyard",
           "--views", "3", "--val-fraction", "0", "--test-views", "0", "--res", "16", "--spp",
           "2", "--shard-size", "1", "--out", str(tmp_path / "ds")]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if " views, " in line]
    assert [line.split(": ")[1].split(",")[0] for line in lines[:3]] == [
        "1/3 views",
        "2/3 views",
        "3/3 views",
    ]
    assert done.stdout.startswith("wrote") and " views, " not in done.stdout


def test_views_kept_from_a_stopped_run_count_as_done_not_as_speed(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", clock)
    out = io.StringIO()
    with Bar("ao", 10, "views", every_s=0, stream=out) as bar:
        bar.skip(4)  # salvaged from the temporary of the shard in flight
        for _ in range(2):
            clock.t += 1
            bar.advance()
    assert out.getvalue().splitlines()[-1] == "ao: 6/10 views, 0:02 elapsed, 1.00/s, 0:04 left"
