"""Scale-out: worker processes, Ray, slices and DDP give the bytes of one sequential run; kills
of a worker or of the driver lose only the shards in flight."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dsgen.pipeline.plan import RenderConfig
from tests.helpers import ball, ground, tiny, write_recipe

VIEWS = 8


@pytest.fixture(scope="module")
def recipe(tmp_path_factory):
    meshes = {"floor.obj": ground(), "ball.ply": ball(0.6, [0.3, 0.6, 0.1])}
    return write_recipe(tmp_path_factory.mktemp("scale"), "sc", "train", meshes)


def args(recipe, out: Path, *extra: str, views: int = VIEWS, res: int = 24, spp: int = 8):
    """The `dsgen render` command line of these tests."""
    size = ["--views", str(views), "--test-views", "0", "--res", str(res), "--spp", str(spp)]
    head = [sys.executable, "-m", "dsgen", "render", "--effect", "ao", "--scenes", str(recipe)]
    return [*head, *size, "--shard-size", "1", "--out", str(out), *extra]


SLOW = {"views": 16, "res": 64, "spp": 512}
"""Views slow enough that a kill lands while tasks are in flight."""


def shards(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*.tar"))}


@pytest.fixture(scope="module")
def sequential(recipe, tmp_path_factory):
    out = tmp_path_factory.mktemp("seq") / "ds"
    subprocess.run(args(recipe, out), check=True, capture_output=True)
    assert len(shards(out)) == VIEWS
    return out


def shard_bytes(out: Path) -> dict[str, bytes]:
    """Every shard's bytes (the render seconds are kept out of the shards)."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*.tar"))}


@pytest.mark.heavy
def test_two_worker_processes_write_the_sequential_bytes(recipe, sequential, tmp_path):
    out = tmp_path / "w2"
    subprocess.run(args(recipe, out, "--workers", "2"), check=True, capture_output=True)
    assert shard_bytes(out) == shard_bytes(sequential)
    assert (out / "dataset.json").exists()


@pytest.mark.heavy
def test_a_ray_cluster_writes_the_sequential_bytes(recipe, sequential, tmp_path, mi):
    ray = pytest.importorskip("ray")
    from dsgen.pipeline.run import render_dataset

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        cfg = RenderConfig(
            effect="ao",
            scenes=(str(recipe),),
            views=VIEWS,
            test_views=0,
            res=24,
            spp=8,
            shard_size=1,
        )
        report = render_dataset(cfg, tmp_path / "ray", executor="ray", show_progress=False)
    finally:
        ray.shutdown()
    assert report.views == VIEWS and report.manifest.complete
    assert shard_bytes(tmp_path / "ray") == shard_bytes(sequential)


@pytest.mark.heavy
def test_slices_from_separate_processes_finalise_into_the_same_data_set(
    recipe, sequential, tmp_path
):
    out = tmp_path / "sliced"
    jobs = [
        subprocess.Popen(
            args(recipe, out, "--task-index", str(i), "--num-tasks", "4"),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for i in range(4)
    ]
    for j in jobs:
        assert j.wait() == 0, j.stderr.read().decode()
    assert not (out / "dataset.json").exists()  # slices leave the manifest to --finalize
    done = subprocess.run(
        args(recipe, out, "--finalize"), check=True, capture_output=True, text=True
    )
    assert "0 tasks missing" in done.stdout
    assert shard_bytes(out) == shard_bytes(sequential)


@pytest.mark.heavy
def test_finalize_reports_missing_tasks(recipe, tmp_path):
    out = tmp_path / "half"
    subprocess.run(
        args(recipe, out, "--task-index", "0", "--num-tasks", "2"), check=True, capture_output=True
    )
    done = subprocess.run(
        args(recipe, out, "--finalize"), check=True, capture_output=True, text=True
    )
    assert f"{VIEWS // 2} tasks missing: train/sc-000001.tar" in done.stdout


def wait_for_shards(out: Path, n: int, timeout: float = 120) -> None:
    deadline = time.time() + timeout
    while len(list(out.rglob("*.tar"))) < n and time.time() < deadline:
        time.sleep(0.02)


@pytest.fixture(scope="module")
def slow_sequential(recipe, tmp_path_factory):
    out = tmp_path_factory.mktemp("slow") / "ds"
    subprocess.run(args(recipe, out, **SLOW), check=True, capture_output=True)
    return out


@pytest.mark.heavy
@pytest.mark.parametrize("victim", ["worker", "driver"])
def test_killed_render_reruns_to_the_same_bytes(recipe, slow_sequential, tmp_path, victim):
    out = tmp_path / victim
    cmd = args(recipe, out, "--workers", "2", **SLOW)
    driver = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    wait_for_shards(out, 1)
    if victim == "driver":
        os.killpg(driver.pid, signal.SIGKILL)  # the driver and its workers, at once
    else:
        children = subprocess.run(
            ["pgrep", "-P", str(driver.pid)], capture_output=True, text=True
        ).stdout.split()
        workers = [
            c
            for c in children
            if "spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes().decode("latin1")
        ]
        assert workers, children
        os.kill(int(workers[-1]), signal.SIGKILL)
    driver.wait(timeout=120)
    if victim == "worker":
        assert driver.returncode != 0, driver.returncode  # a dead worker stops the render
    subprocess.run(["pkill", "-9", "-g", str(driver.pid)], capture_output=True)
    present = len(list(out.rglob("*.tar")))
    assert present < SLOW["views"], present  # interrupted for real
    debug = {**os.environ, "DSGEN_DEBUG": "1"}  # a failure shows its traceback
    rerun = subprocess.run(cmd, capture_output=True, text=True, env=debug)
    assert rerun.returncode == 0, rerun.stderr
    assert shard_bytes(out) == shard_bytes(slow_sequential)
    leftover = sorted(p.name for p in out.rglob("*.tmp"))
    assert not leftover, leftover


@pytest.mark.heavy
def test_ddp_training_on_two_cpu_processes(recipe, tmp_path, mi):
    from dsgen.pipeline.run import render_dataset

    cfg = tiny(recipe, "ao", views=6, shard_size=1)
    render_dataset(cfg, tmp_path / "ds", show_progress=False)
    torchrun = Path(sys.executable).with_name("torchrun")
    cmd = [
        str(torchrun),
        "--nproc-per-node",
        "2",
        "--master-port",
        "29517",
        "-m",
        "dsgen",
        "train",
        str(tmp_path / "ds"),
        "--out",
        str(tmp_path / "run"),
        "--steps",
        "4",
        "--batch-size",
        "2",
        "--checkpoint-every",
        "2",
        "--device",
        "cpu",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    import torch

    state = torch.load(tmp_path / "run/checkpoint.pt", weights_only=True)
    assert state["step"] == 4
    resumed = subprocess.run(
        [*cmd[:-4], "--steps", "6", "--checkpoint-every", "2", "--device", "cpu", "--resume"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert torch.load(tmp_path / "run/checkpoint.pt", weights_only=True)["step"] == 6


@pytest.mark.heavy
def test_augment_on_ray_equals_local(recipe, sequential, tmp_path):
    import shutil

    ray = pytest.importorskip("ray")
    from dsgen.datasets.augmenting import augment_dataset

    shutil.copytree(sequential, tmp_path / "local")
    shutil.copytree(sequential, tmp_path / "ray")
    augment_dataset(tmp_path / "local", show_progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        meta = augment_dataset(tmp_path / "ray", show_progress=False, executor="ray")
    finally:
        ray.shutdown()
    assert meta.samples["train"] + meta.samples["val"] == 6 * VIEWS
    assert shards(tmp_path / "ray") == shards(tmp_path / "local")


def test_a_worker_exception_stops_the_workers_and_is_raised_by_the_driver(recipe, tmp_path, mi):
    """A task that fails in a worker (its scene is not in the job: a KeyError there) comes back
    as that exception, with the worker's traceback as its cause; the other worker is stopped
    and no process is left behind."""
    import multiprocessing

    from dsgen.pipeline import executors
    from dsgen.pipeline.plan import Task, resolve

    job = resolve(tiny(recipe, "ao", views=4, shard_size=1))
    bad = Task("train", "nowhere", 0, 1, job.cfg.spp)
    with pytest.raises(KeyError) as failed:
        executors.in_processes(job, tmp_path, None, [bad, *job.tasks], 2, 1, lambda n, k: None)
    cause = str(failed.value.__cause__)
    assert "in render worker" in cause and "'nowhere'" in cause and "Traceback" in cause
    assert multiprocessing.active_children() == []
