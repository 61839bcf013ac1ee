"""Long work that stops cleanly and resumes: SIGINT and SIGTERM end a render with one line (views
done, shards complete, the command that resumes) and exit 130 / 143; the rerun keeps the
complete samples of the interrupted shard, renders only the missing views and ends with the
bytes of an uninterrupted render. Cut temporaries are truncated to their good samples, one of
another render is discarded; train checkpoints on SIGTERM and resumes from that step."""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from dsgen.storage.shards import read_samples, salvage
from tests.helpers import as_in_a_terminal

pytestmark = pytest.mark.heavy  # each test signals or kills real render and train processes

ROOT = Path(__file__).parents[2]
RENDER = ["render", "--effect", "ao", "--scenes", "courtyard", "--views", "6", "--val-fraction",
          "0", "--test-views", "0", "--res", "64", "--spp", "64", "--shard-size", "6"]  # fmt: skip
SHARD = "train/courtyard-000000.tar"


def dsgen(*args, env=None, sigint=as_in_a_terminal, **kw) -> subprocess.Popen:
    env = {**os.environ, "DSGEN_PROGRESS_SECONDS": "0", **(env or {})}
    return subprocess.Popen([sys.executable, "-m", "dsgen", *map(str, args)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint, **kw)  # fmt: skip


def run(*args) -> subprocess.CompletedProcess:
    p = dsgen(*args)
    out, err = p.communicate(timeout=600)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


@pytest.fixture(scope="module")
def want(tmp_path_factory):
    """The uninterrupted render."""
    out = tmp_path_factory.mktemp("stop") / "want"
    done = run(*RENDER, "--out", out)
    assert done.returncode == 0, done.stderr
    return out


def files(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "timing" not in p.parts
    }


def begun(want: Path, out: Path) -> None:
    """`out` as a render of RENDER that wrote nothing yet (its render.json alone)."""
    out.mkdir(parents=True)
    (out / "render.json").write_bytes((want / "render.json").read_bytes())


def dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def stale_name(shard: Path) -> Path:
    return shard.with_name(
        f"{shard.name}.{uuid.uuid4().hex[:12]}.{dead_pid()}@{socket.gethostname()}.tmp"
    )


@pytest.mark.parametrize(
    "sig, code, k",
    [
        (signal.SIGINT, 130, 1),
        (signal.SIGTERM, 143, 3),
        pytest.param(signal.SIGINT, 130, 3, marks=pytest.mark.slow),
        pytest.param(signal.SIGTERM, 143, 1, marks=pytest.mark.slow),
    ],
)
def test_a_stopped_render_resumes_inside_its_shard(want, tmp_path, sig, code, k):
    out = tmp_path / "got"
    p = dsgen(*RENDER, "--out", out)
    for line in p.stderr:  # progress lines: one per view without a terminal
        if f" {k}/6 views" in line:
            p.send_signal(sig)
            break
    _, err = p.communicate(timeout=600)
    assert p.returncode == code, err
    last = err.strip().splitlines()[-1]
    name = signal.Signals(sig).name
    assert (
        f"dsgen: stopped by {name}: " in last and "of 6 views done, 0 of 1 shards complete" in last
    )
    done = int(re.search(r"(\d+) of 6 views done", last)[1])
    assert k <= done < 6
    assert not (out / SHARD).exists()  # the shard in flight is a temporary, resumable
    command = shlex.split(last.split("resume with: ", 1)[1])
    assert command[:2] == ["dsgen", "render"] and command[2:] == [*RENDER[1:], "--out", str(out)]
    again = run(*command[1:])
    assert again.returncode == 0, again.stderr
    assert f"rendered {6 - done} views" in again.stdout  # only the missing ones
    assert files(out) == files(want)
    assert not list(out.rglob("*.tmp"))


def test_a_background_render_keeps_sigint_ignored(want, tmp_path):
    """A render started in the background of a script (SIGINT ignored, as `cmd &` leaves it) is
    not stopped by a Ctrl-C meant for the script's terminal: it ends its work, exit 0."""
    out = tmp_path / "bg"
    ignored = lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)  # noqa: E731
    p = dsgen(*RENDER, "--out", out, sigint=ignored)
    for line in p.stderr:
        if " 1/6 views" in line:
            p.send_signal(signal.SIGINT)
            break
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert files(out) == files(want)


def test_cut_temporaries_are_truncated_to_their_good_samples(want, tmp_path):
    """A stale temporary cut anywhere (inside a header, inside an EXR, at a member's end) keeps
    the samples before the cut; the rerun renders the rest and equals the uninterrupted shard."""
    import tarfile

    data = (want / SHARD).read_bytes()
    whole = len(list(read_samples(want / SHARD)))
    with tarfile.open(want / SHARD) as tar:
        members = tar.getmembers()
    last = members[-1]  # the last sample's json
    cuts = (
        700,  # inside the first EXR
        members[4].offset + 100,  # inside a header
        members[7].offset_data + members[7].size,  # at a member's end, mid-sample
        last.offset_data + last.size // 2,  # inside the last sample's json
    )
    for cut in cuts:
        out = tmp_path / f"cut{cut}"
        begun(want, out)
        tmp = stale_name(out / SHARD)
        tmp.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data[:cut])
        good = sum(len(m) == 3 for _, m in salvage(tmp))
        assert good < whole
        again = run(*RENDER, "--out", out)
        assert again.returncode == 0, again.stderr
        assert f"rendered {whole - good} views" in again.stdout, (cut, again.stdout)
        assert (out / SHARD).read_bytes() == data and not tmp.exists()


def test_a_worker_process_resumes_a_temporary_of_a_scene_it_has_not_loaded(want, tmp_path):
    """With --workers, the process that picks up the shard has rendered nothing yet: checking
    the temporary's samples against this render (their recipe among it) must load the scene
    first, not fail on it (the KeyError a killed render's rerun met now and then)."""
    data = (want / SHARD).read_bytes()
    out = tmp_path / "out"
    begun(want, out)
    tmp = stale_name(out / SHARD)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_bytes(data[: len(data) // 2])
    good = sum(len(m) == 3 for _, m in salvage(tmp))
    assert good > 0
    again = run(*RENDER, "--workers", "2", "--out", out)
    assert again.returncode == 0, again.stderr
    assert f"rendered {6 - good} views" in again.stdout, again.stdout
    assert (out / SHARD).read_bytes() == data and not tmp.exists()


def test_a_temporary_of_another_render_is_discarded_with_a_message(want, tmp_path):
    other = tmp_path / "other"
    assert run(*RENDER, "--seed", "5", "--out", other).returncode == 0
    out = tmp_path / "out"
    begun(want, out)
    tmp = stale_name(out / SHARD)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_bytes((other / SHARD).read_bytes()[:-5000])
    again = run(*RENDER, "--out", out)
    assert again.returncode == 0, again.stderr
    assert "discarding" in again.stderr and "another configuration (seed" in again.stderr
    assert "rendered 6 views" in again.stdout
    assert (out / SHARD).read_bytes() == (want / SHARD).read_bytes()


def test_train_checkpoints_on_sigterm_and_resumes_from_that_step(want, tmp_path):
    run_dir = tmp_path / "run"
    args = ["train", want, "--out", run_dir, "--steps", "400", "--batch-size", "2", "--crop",
            "32", "--checkpoint-every", "1000", "--val-every", "1000"]  # fmt: skip
    p = dsgen(*args)
    for line in p.stderr:
        m = re.search(r"train: (\d+)/400 steps", line)
        if m and int(m[1]) >= 20:
            p.send_signal(signal.SIGTERM)
            break
    _, err = p.communicate(timeout=600)
    assert p.returncode == 143, err
    last = err.strip().splitlines()[-1]
    step = int(re.search(r"stopped at step (\d+) of 400; checkpoint.pt saved", last)[1])
    import torch

    state = torch.load(run_dir / "checkpoint.pt", weights_only=True)
    assert state["step"] == step >= 20
    command = shlex.split(last.split("resume with: ", 1)[1])
    assert command[-1] == "--resume"
    again = run(*command[1:])
    assert again.returncode == 0, again.stderr
    assert "step 400" in again.stdout
    rows = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert rows[-1]["step"] == 400


STOPS = {
    "workers": (("--workers", "2"), signal.SIGTERM, False),
    "ray": (("--executor", "ray"), signal.SIGTERM, False),
    "workers-ctrl-c": (("--workers", "2"), signal.SIGINT, True),
    "workers-slurm": (("--workers", "2"), signal.SIGTERM, True),
}
"""How a render is stopped: (its executor, the signal, whether every process of its group gets
it: Ctrl-C signals the terminal's foreground group, Slurm every process of the job step)."""


@pytest.mark.parametrize(
    "stop",
    # ray's start-up is most of its time; its stop path is the workers' (-m slow runs it)
    [pytest.param(v, marks=pytest.mark.slow) if k == "ray" else v for k, v in STOPS.items()],
    ids=STOPS.keys(),
)
def test_a_stopped_render_stops_its_workers_and_the_rerun_completes(want, tmp_path, stop):
    """SIGTERM to the driver alone: `--workers 2` forwards it to the workers (this once hung a
    fresh-clone CI run for good: a worker stopped inside ProcessPoolExecutor's shared result
    queue had left its lock held); `--executor ray` keeps dsgen's handler (ray.init's own
    exited with code 15 and a stack dump) and ends its Ray session (cancelling its tasks crashed
    Ray in 1 of 5 runs, exit code 1). Ctrl-C and Slurm's SIGTERM reach the workers too. Each way
    the line and exit code are a local render's, and the rerun ends with the uninterrupted
    bytes."""
    executor, sig, group = stop
    if "ray" in executor:
        pytest.importorskip("ray")
    out = tmp_path / "w"
    p = dsgen(*RENDER[:-1], "1", *executor, "--out", out, start_new_session=True)  # 6 shards
    for line in p.stderr:
        if " 1/6 views" in line:
            if group:
                os.killpg(p.pid, sig)
            else:
                p.send_signal(sig)
            break
    _, err = p.communicate(timeout=600)
    name = signal.Signals(sig).name
    assert p.returncode == {"SIGTERM": 143, "SIGINT": 130}[name], err
    last = err.strip().splitlines()[-1]
    assert f"dsgen: stopped by {name}: " in last and "resume with: dsgen render" in last
    assert len(list((out / "train").glob("*.tar"))) < 6  # interrupted for real
    command = shlex.split(last.split("resume with: ", 1)[1])
    again = run(*command[1:])
    assert again.returncode == 0, again.stderr
    shards = sorted((out / "train").glob("*.tar"))
    assert len(shards) == 6 and not list(out.rglob("*.tmp"))
    want_views = [m for _, m in read_samples(want / SHARD)]
    got_views = [m for s in shards for _, m in read_samples(s)]
    assert got_views == want_views  # the same samples, one per shard


def test_a_stop_that_a_library_rewraps_at_start_up_is_still_the_stop():
    """A SIGTERM inside a dataclass's creation (Python wraps what a field's __set_name__ raises
    in a RuntimeError) ends `dsgen` as the stop: its exit code and one line, no traceback."""
    code = (
        "import runpy, signal, os, dataclasses, sys\n"
        "from dsgen import entry, stopping\n"
        "stopping.install(interrupt=True)\n"
        "class Bad:\n"
        "    def __set_name__(self, owner, name):\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "import dsgen.cli\n"
        "def app():\n"
        "    class Late:\n"
        "        x = Bad()\n"
        "dsgen.cli.app = app\n"
        "entry.main()\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 143, done.stderr
    assert done.stderr.strip() == "dsgen: interrupted (SIGTERM)", done.stderr
