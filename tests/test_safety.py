"""Users' data is never lost: damaged shards are refused by every reader (never re-hashed), no
command writes into another data set or outside its own, every failure is one line and exit 2,
temporaries are owned, and a killed command rerun gives the bytes of an uninterrupted one."""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import socket
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from dsgen.cli import app
from dsgen.sample import decode
from dsgen.schema import ATTRIBUTES
from dsgen.storage import exr
from dsgen.storage.shards import (
    ShardWriter,
    is_stale,
    owned_tmp,
    read_samples,
    remove_stale,
    sha256,
)
from tests.helpers import ball, ground, write_recipe

pytestmark = pytest.mark.heavy  # its module fixtures render and train; commands killed anywhere

TINY = ("--views", "4", "--test-views", "2", "--val-fraction", "0.25", "--res", "16")
TINY += ("--spp", "2", "--test-spp", "2", "--shard-size", "2")


def cli(*args) -> object:
    return CliRunner().invoke(app, [str(a) for a in args])


def one_line_error(result, message: str, code: int = 2, progress: bool = False) -> None:
    """Exit `code` with one line holding `message` (after the progress bar, when the failure
    comes mid-way through the work)."""
    assert result.exit_code == code, result.output
    lines = result.output.strip().splitlines()
    assert message in lines[-1], result.output
    assert len(lines) == 1 or progress and len(lines) == 2 and "samples" in lines[0], lines


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def recipes(tmp_path_factory) -> str:
    d = tmp_path_factory.mktemp("safe")
    meshes = {"floor.obj": ground(), "ball.ply": ball(0.5, [0.2, 0.5, 0.1])}
    train = write_recipe(d, "st", "train", meshes)
    test = write_recipe(d, "su", "test", meshes)
    return f"{train},{test}"


@pytest.fixture(scope="module")
def base(recipes, tmp_path_factory, mi) -> Path:
    """An AO data set: 3 train, 1 val, 2 test samples, two samples per shard where it can."""
    out = tmp_path_factory.mktemp("base") / "ds"
    r = cli("render", "--effect", "ao", "--scenes", recipes, "--out", out, *TINY)
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def second(tmp_path_factory, mi) -> Path:
    """Another AO data set, of a scene with another name (so that its keys differ from base's)."""
    d = tmp_path_factory.mktemp("second")
    recipe = write_recipe(
        d, "sx", "train", {"floor.obj": ground(), "ball.ply": ball(0.4, [0, 0.4, 0])}
    )
    r = cli("render", "--effect", "ao", "--scenes", recipe, "--out", d / "ds", *TINY)
    assert r.exit_code == 0, r.output
    return d / "ds"


@pytest.fixture
def ds(base, tmp_path) -> Path:
    shutil.copytree(base, tmp_path / "ds")
    return tmp_path / "ds"


def cut_after_first_sample(shard: Path) -> None:
    """Truncate a shard's bytes where its second sample begins: tar still reads what is left."""
    with tarfile.open(shard) as tar:
        infos = tar.getmembers()
    first = infos[0].name.partition(".")[0]
    offset = next(i.offset for i in infos if i.name.partition(".")[0] != first)
    data = shard.read_bytes()[:offset]
    shard.write_bytes(data)
    assert len(list(read_samples(shard))) == 1


def rewrite_sample(shard: Path, ds: Path, change) -> str:
    """Rewrite a shard's first sample with `change(arrays)` applied and update dataset.json's
    checksum, so that only the values are wrong (what verify's value checks must catch)."""
    samples = list(read_samples(shard))
    key, members = samples[0]
    arrays, ref, meta = decode(members)
    change(arrays)
    members["attrs.exr"] = exr.encode([ATTRIBUTES[n] for n in meta["attributes"]], arrays)
    shard.unlink()
    with ShardWriter(shard) as w:
        for k, m in [(key, members), *samples[1:]]:
            w.write(k, m)
    meta_ds = json.loads((ds / "dataset.json").read_text())
    for e in meta_ds["shards"]:
        if ds / e["path"] == shard:
            e["sha256"] = sha256(shard)
    (ds / "dataset.json").write_text(json.dumps(meta_ds))
    return key


# ---------------------------------------------------------------- damaged shards are refused


def test_a_shard_cut_at_a_sample_boundary_is_refused_by_every_reader(ds, tmp_path):
    shard = ds / "train/st-000000.tar"
    cut_after_first_sample(shard)
    before = snapshot(ds)
    named = "st-000000.tar"
    for args in (
        ("augment", ds),
        ("augment", ds, "--out", tmp_path / "aug"),
        ("merge", ds, "--out", tmp_path / "merged"),
        ("stats", ds),
        ("preview", ds, "--out", tmp_path / "pv"),
        ("train", ds, "--out", tmp_path / "run", "--steps", "1"),
    ):
        r = cli(*args)
        one_line_error(r, named)
        assert "dsgen verify" in r.output, r.output
    assert snapshot(ds) == before  # nothing re-hashed, nothing added
    for made in ("aug", "merged", "pv", "run"):
        assert not (tmp_path / made).exists(), made
    r = cli("verify", ds)
    assert r.exit_code == 1
    assert "train/st-000000.tar: sha256 differs from dataset.json (damaged)" in r.output
    assert "train/st-000000.tar: 1 samples, dataset.json says 2" in r.output


def test_augment_never_overwrites_another_data_set(ds, base, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(base, other)
    before = snapshot(other)
    one_line_error(cli("augment", ds, "--out", other), "but no augment.json")
    assert snapshot(other) == before
    # A complete augment into a new folder, run again: the same command resumes (nothing to
    # do); the same folder from another source or transforms is refused.
    assert cli("augment", ds, "--out", tmp_path / "aug").exit_code == 0
    done = snapshot(tmp_path / "aug")
    assert cli("augment", ds, "--out", tmp_path / "aug").exit_code == 0
    assert snapshot(tmp_path / "aug") == done
    one_line_error(
        cli("augment", ds, "--out", tmp_path / "aug", "--all8"), "holds a different augment run"
    )
    assert snapshot(tmp_path / "aug") == done


def test_shard_paths_outside_the_data_set_are_refused(ds, tmp_path):
    outside = tmp_path / "other/train"
    outside.mkdir(parents=True)
    shutil.copy(ds / "train/st-000000.tar", outside / "x.tar")
    meta = json.loads((ds / "dataset.json").read_text())
    meta["shards"][0]["path"] = "../other/train/x.tar"
    (ds / "dataset.json").write_text(json.dumps(meta))
    for args in (("augment", ds), ("stats", ds), ("train", ds, "--out", tmp_path / "r")):
        one_line_error(cli(*args), "shard path '../other/train/x.tar' leaves the data set")
    r = cli("verify", ds)
    assert r.exit_code == 1 and "leaves the data set" in r.output, r.output
    assert sorted(p.name for p in outside.iterdir()) == ["x.tar"]
    assert not list(tmp_path.glob("other/train/*-aug.tar"))


def tiny_with(**changes: str) -> list[str]:
    """TINY with some options changed (`res="24"`) or added."""
    options = dict(zip(TINY[::2], TINY[1::2], strict=True))
    options.update({f"--{k.replace('_', '-')}": v for k, v in changes.items()})
    return [x for kv in options.items() for x in kv]


def test_finalize_with_another_seed_or_res_is_refused(ds, recipes):
    before = snapshot(ds)
    for name, value in (("seed", "5"), ("res", "24")):
        args = tiny_with(**{name: value})
        r = cli("render", "--effect", "ao", "--scenes", recipes, "--out", ds, *args, "--finalize")
        one_line_error(r, f"holds a different render (differs in: {name})")
    assert snapshot(ds) == before
    r = cli("render", "--effect", "ao", "--scenes", recipes, "--out", ds, *TINY, "--finalize")
    assert r.exit_code == 0 and json.loads((ds / "dataset.json").read_bytes()) == json.loads(
        before["dataset.json"]
    )


def test_nan_in_the_data_stops_training_and_augment(ds, tmp_path):
    key = rewrite_sample(ds / "train/st-000000.tar", ds, lambda a: a["Ps"].__setitem__(0, np.nan))
    r = cli("train", ds, "--out", tmp_path / "r", "--steps", "2", "--crop", "0")
    one_line_error(r, f"sample '{key}' has NaN/Inf values in Ps")
    assert not (tmp_path / "r/checkpoint.pt").exists()
    before = snapshot(ds)
    one_line_error(cli("augment", ds), f"sample '{key}' has NaN/Inf values in Ps", progress=True)
    assert snapshot(ds) == before  # no -aug shard, no temporary left
    assert cli("stats", ds, "--out", tmp_path / "s.json").exit_code == 0
    table = json.loads((tmp_path / "s.json").read_text())
    assert table["train"]["Ps.X"]["nonfinite"] == 16  # one row of a 16 px image
    assert table["train"]["Ps.Z"]["nonfinite"] >= 1 and table["train"]["Ns.X"]["nonfinite"] == 0
    assert np.isfinite(table["train"]["Ps.X"]["mean"])


def test_a_diverging_run_stops_and_keeps_its_last_good_checkpoint(base, tmp_path):
    run = tmp_path / "r"
    r = cli(
        "train", base, "--out", run, "--steps", "40", "--optimiser", "sgd", "--lr", "1e12",
        "--checkpoint-every", "1", "--val-every", "1000", "--crop", "0",
    )  # fmt: skip
    assert r.exit_code == 2, r.output
    assert "not finite" in r.output or "loss is nan" in r.output, r.output
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    assert all(torch.isfinite(v).all() for v in state["model"].values())
    assert 1 <= state["step"] < 40


# ---------------------------------------------------------------- owned temporaries


def test_only_temporaries_of_writers_that_are_gone_are_removed(tmp_path):
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    (tmp_path / "train").mkdir()
    mine = owned_tmp(tmp_path / "train/a.tar")
    dead = tmp_path / f"train/b.tar.0123456789ab.{gone.stdout.strip()}@{socket.gethostname()}.tmp"
    remote = tmp_path / "train/c.tar.0123456789ab.1@another-host.example.tmp"
    legacy = tmp_path / "train/d.tar.0123456789ab.tmp"
    zombie = subprocess.Popen([sys.executable, "-c", "pass"])  # exits, not reaped yet
    time.sleep(1.0)
    unreaped = tmp_path / f"train/e.tar.0123456789ab.{zombie.pid}@{socket.gethostname()}.tmp"
    for p in (mine, dead, remote, legacy, unreaped):
        p.write_bytes(b"partial")
    assert not is_stale(mine) and is_stale(dead) and not is_stale(remote) and is_stale(legacy)
    assert is_stale(unreaped)  # a killed writer whose parent has not reaped it is gone
    zombie.wait()
    (tmp_path / "timing/train").mkdir(parents=True)  # a killed worker's timing file, deeper
    timing = (
        tmp_path
        / f"timing/train/b.json.0123456789ab.{gone.stdout.strip()}@{socket.gethostname()}.tmp"
    )
    timing.write_bytes(b"partial")
    assert remove_stale(tmp_path) == sorted([mine, remote])
    assert sorted(p.name for p in (tmp_path / "train").iterdir()) == sorted(
        [mine.name, remote.name]
    )
    assert not timing.exists()


def test_verify_reports_leftover_temporaries_counts_sizes_and_effect(ds):
    owned_tmp(ds / "train/st-000000.tar").write_bytes(b"x")
    meta = json.loads((ds / "dataset.json").read_text())
    meta["resolution"] = [24, 24]
    meta["shards"][0]["samples"] = 3
    (ds / "dataset.json").write_text(json.dumps(meta))
    r = cli("verify", ds)
    assert r.exit_code == 1, r.output
    assert "leftover temporary file (a writer may still run)" in r.output
    assert "train/st-000000.tar: 2 samples, dataset.json says 3" in r.output
    assert "images are [(16, 16)], dataset.json says (24, 24) (H, W)" in r.output
    meta["effect"] = "xyz"
    (ds / "dataset.json").write_text(json.dumps(meta))
    r = cli("verify", ds)
    assert r.exit_code == 1 and "unknown effect 'xyz'" in r.output


def test_two_identical_renders_into_one_folder_both_succeed(recipes, base, tmp_path):
    out = tmp_path / "twice"
    cmd = [sys.executable, "-m", "dsgen", "render", "--effect", "ao", "--scenes", recipes,
           "--out", str(out), *TINY]  # fmt: skip
    env = {**os.environ, "DRJIT_NUM_THREADS": "1"}
    first = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    second = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    for p in (first, second):
        output = p.communicate(timeout=300)[0].decode()
        assert p.returncode == 0, output
    assert cli("verify", out).exit_code == 0
    assert {k: v for k, v in snapshot(out).items() if k.endswith(".tar")} == {
        k: v for k, v in snapshot(base).items() if k.endswith(".tar")
    }


# ---------------------------------------------------------------- one error path


def checkpoints(run: Path) -> list[Path]:
    """The run's checkpoints: the last and, with a val split, the best."""
    return [p for p in (run / "checkpoint.pt", run / "best.pt") if p.is_file()]


def cut_checkpoint(run: Path) -> None:
    for path in checkpoints(run):
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])


@pytest.fixture(scope="module")
def trained(base, tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("run") / "r"
    r = cli("train", base, "--out", run, "--steps", "2", "--crop", "0")
    assert r.exit_code == 0, r.output
    return run


@pytest.mark.parametrize(
    "fault, message",
    [
        ("checkpoint cut", "is damaged or not a checkpoint"),
        ("checkpoint empty", "is damaged or not a checkpoint"),
        ("checkpoint of json", "is damaged or not a checkpoint"),
        ("manifest key", "lacks shards; expected a dsgen manifest"),
        ("manifest json", "is not valid JSON"),
        ("exr bytes", "st-000000"),
        ("tar header", "st-000000.tar"),
        ("out is a file", "is a file"),
        ("disk full", "No space left on device"),
        ("parent is a file", "Not a directory"),
    ],
)
def test_faults_are_one_line_and_exit_2(fault, message, ds, trained, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    args = ("evaluate", run, ds)
    if fault == "checkpoint cut":
        cut_checkpoint(run)
    elif fault == "checkpoint empty":
        for path in checkpoints(run):
            path.write_bytes(b"")
    elif fault == "checkpoint of json":
        for path in checkpoints(run):
            path.write_text("{}")
    elif fault == "manifest key":
        meta = json.loads((ds / "dataset.json").read_text())
        del meta["shards"]
        (ds / "dataset.json").write_text(json.dumps(meta))
        args = ("stats", ds)
    elif fault == "manifest json":
        (ds / "dataset.json").write_text('{"effect": "ao", ')
        args = ("verify", ds)
    elif fault == "exr bytes":
        shard = ds / "train/st-000000.tar"
        with tarfile.open(shard) as tar:
            info = next(i for i in tar.getmembers() if i.name.endswith("attrs.exr"))
        data = bytearray(shard.read_bytes())
        data[info.offset_data + 20 : info.offset_data + 60] = b"\xff" * 40
        shard.write_bytes(bytes(data))
        meta = json.loads((ds / "dataset.json").read_text())
        meta["shards"][0]["sha256"] = sha256(shard)  # damage that the checksum cannot see
        (ds / "dataset.json").write_text(json.dumps(meta))
        args = ("stats", ds)
    elif fault == "tar header":
        shard = ds / "train/st-000000.tar"
        data = bytearray(shard.read_bytes())
        data[100:160] = b"\x01" * 60
        shard.write_bytes(bytes(data))
        meta = json.loads((ds / "dataset.json").read_text())
        meta["shards"][0]["sha256"] = sha256(shard)
        (ds / "dataset.json").write_text(json.dumps(meta))
        args = ("preview", ds, "--out", tmp_path / "pv")
    elif fault == "out is a file":
        (tmp_path / "f").write_text("keep")
        args = ("augment", ds, "--out", tmp_path / "f")
    elif fault == "disk full":
        args = ("stats", ds, "--out", "/dev/full")
    elif fault == "parent is a file":
        (tmp_path / "f").write_text("keep")
        args = ("train", ds, "--out", tmp_path / "f/run", "--steps", "1")
    one_line_error(cli(*args), message, progress=fault in ("exr bytes", "disk full"))
    if fault.startswith("checkpoint"):
        for more in (
            ("shade", run, ds / "x.exr", "--out", tmp_path / "o.exr"),
            ("export", run, "--out", tmp_path / "o.onnx"),
            ("train", ds, "--out", run, "--resume"),
        ):
            config = (run / "config.json").read_bytes()
            one_line_error(cli(*more), message)
            assert (run / "config.json").read_bytes() == config  # resume checks before writing
        assert not (tmp_path / "o.exr").exists() and not (tmp_path / "o.onnx").exists()
    if fault in ("out is a file", "parent is a file"):
        assert (tmp_path / "f").read_text() == "keep"


def test_debug_shows_the_traceback(ds, trained, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    for path in checkpoints(run):
        path.write_bytes(b"")
    r = CliRunner().invoke(app, ["--debug", "evaluate", str(run), str(ds)])
    assert isinstance(r.exception, ValueError) and "is damaged" in str(r.exception)
    os.environ.pop("DSGEN_DEBUG")
    r = CliRunner().invoke(app, ["evaluate", str(run), str(ds)], env={"DSGEN_DEBUG": "1"})
    assert isinstance(r.exception, ValueError)


def test_a_run_of_another_effect_or_without_cuda_is_refused(ds, trained, tmp_path, recipes):
    dof = tmp_path / "dof"
    r = cli("render", "--effect", "dof", "--scenes", recipes, "--out", dof, *TINY)
    assert r.exit_code == 0, r.output
    one_line_error(cli("evaluate", trained, dof), "dof' is a dof data set")
    one_line_error(cli("train", dof, "--out", trained, "--resume"), "holds a ao network")
    if not torch.cuda.is_available():
        one_line_error(
            cli("train", ds, "--out", tmp_path / "c", "--device", "cuda"), "has no CUDA device"
        )
        assert not (tmp_path / "c").exists()


# ---------------------------------------------------------------- kill -9, then rerun


def killed_then_rerun(cmd: list[str], first: str, delay: float, folder: Path) -> bool:
    """Run `cmd`, wait until a file matching glob `first` appears under `folder` (work is under
    way), SIGKILL it `delay` seconds later, then run it again to completion. Whether the kill
    came before the end."""
    env = {**os.environ, "DRJIT_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while proc.poll() is None and not list(folder.glob(first)):
        time.sleep(0.01)
    time.sleep(delay)
    killed = proc.poll() is None
    proc.kill()
    proc.wait()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return killed


DSGEN = [sys.executable, "-m", "dsgen"]


def tars_and_manifest(folder: Path) -> dict:
    out = {k: v for k, v in snapshot(folder).items() if k.endswith(".tar")}
    out["dataset.json"] = json.loads((folder / "dataset.json").read_text())
    return out


SEEDS = [0, *(pytest.param(seed, marks=pytest.mark.slow) for seed in (1, 2))]
"""Kill points drawn by seed: the first in the CI gate, the others with -m slow."""


@pytest.mark.parametrize("seed", SEEDS[:2])
def test_render_killed_anywhere_then_rerun_equals_an_uninterrupted_one(
    seed, recipes, base, tmp_path
):
    out = tmp_path / "r"
    cmd = [*DSGEN, "render", "--effect", "ao", "--scenes", recipes, "--out", str(out), *TINY]
    delay = float(np.random.default_rng(seed).uniform(0, 1))
    killed_then_rerun(cmd, "*/*.tar", delay, out)
    assert cli("verify", out).exit_code == 0
    assert tars_and_manifest(out) == tars_and_manifest(base)
    assert not list(out.rglob("*.tmp"))


@pytest.mark.parametrize("seed", SEEDS)
def test_augment_and_merge_killed_anywhere_then_rerun_equal_uninterrupted_ones(
    seed, base, second, tmp_path
):
    rng = np.random.default_rng(seed)
    want = tmp_path / "want"
    for args in (("augment", base, "--out", want / "aug"), ("merge", second, want / "aug", "--out",
                 want / "merged")):  # fmt: skip
        assert cli(*args).exit_code == 0
    got = tmp_path / "got"
    augment = [*DSGEN, "augment", str(base), "--out", str(got / "aug")]
    killed_then_rerun(augment, "*/*.tar", rng.uniform(0, 0.3), got / "aug")
    merge = [*DSGEN, "merge", str(second), str(got / "aug"), "--out", str(got / "merged")]
    killed_then_rerun(merge, "*/*.tar", rng.uniform(0, 0.05), got / "merged")
    for name in ("aug", "merged"):
        assert cli("verify", got / name).exit_code == 0
        a, b = tars_and_manifest(got / name), tars_and_manifest(want / name)
        if name == "merged":  # the inputs' paths differ (want/ against got/)
            a["dataset.json"].pop("merged_from"), b["dataset.json"].pop("merged_from")
        assert a == b, name


def trained_state(run: Path) -> tuple[dict, list]:
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    losses = [
        (row["step"], row["loss"])
        for row in map(json.loads, (run / "metrics.jsonl").read_text().splitlines())
    ]
    return state, losses


TRAIN = ["--steps", "40", "--checkpoint-every", "8", "--val-every", "16", "--crop", "8"]
TRAIN += ["--batch-size", "2", "--cache-mb", "0", "--threads", "1"]  # a set count: bitwise


@pytest.fixture(scope="module")
def uninterrupted(base, tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("train") / "want"
    subprocess.run([*DSGEN, "train", str(base), "--out", str(run), *TRAIN], check=True,
                   env={**os.environ, "OMP_NUM_THREADS": "1"}, capture_output=True)  # fmt: skip
    return run


@pytest.mark.parametrize("seed", SEEDS)
def test_train_killed_anywhere_then_resumed_equals_an_uninterrupted_run(
    seed, base, uninterrupted, tmp_path
):
    got = tmp_path / "got"
    cmd = [*DSGEN, "train", str(base), "--out", str(got), *TRAIN, "--resume"]
    killed_then_rerun(cmd, "checkpoint.pt", float(np.random.default_rng(seed).uniform(0, 1)), got)
    (a, la), (b, lb) = trained_state(got), trained_state(uninterrupted)
    assert a["step"] == b["step"] == 40 and la == lb
    for part in ("model", "optimiser"):
        assert torch.equal(
            torch.cat([t.flatten() for t in _tensors(a[part])]),
            torch.cat([t.flatten() for t in _tensors(b[part])]),
        ), part


def _tensors(tree) -> list[torch.Tensor]:
    """Every tensor in a (nested) state dict, in a fixed order."""
    if isinstance(tree, torch.Tensor):
        return [tree.float()]
    if isinstance(tree, dict):
        return [t for k in sorted(tree, key=str) for t in _tensors(tree[k])]
    if isinstance(tree, list | tuple):
        return [t for x in tree for t in _tensors(x)]
    return [torch.tensor(float(tree))] if isinstance(tree, int | float) else []


# ---------------------------------------------------------------- bad scenes, maps and images


@pytest.mark.parametrize(
    "case, message",
    [
        ("camera sees nothing", "camera 0 sees no surface"),
        ("camera inside", "camera 0 sits inside an object (100% of its hits are back faces)"),
        ("camera at its target", "camera 0 has its target at its origin"),
        ("zero area", "has zero surface area"),
        ("absurd size", "spans 6e+06 m; expected at most 100000 m"),
        ("corrupt texture", "cannot read image"),
        ("negative envmap", "has 3 negative values; expected radiance >= 0"),
        ("nan envmap", "must be a finite RGB lat-long image"),
    ],
)
def test_bad_scenes_maps_and_images_are_refused_before_writing(case, message, tmp_path, mi):
    from dsgen.scene.envmaps import write_exr

    meshes = {"floor.obj": ground(), "ball.ply": ball(0.5, [0.2, 0.5, 0.1])}
    extra, effect = [], "ao"
    camera = {
        "camera sees nothing": ([0, 5, 0], [0.1, 50, 0]),
        "camera inside": ([0.2, 0.5, 0.1], [1, 0.5, 0]),
        "camera at its target": ([1, 1, 1], [1, 1, 1]),
    }.get(case)
    if case == "zero area":
        (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
        recipe = tmp_path / "flat.toml"
        recipe.write_text('name = "flat"\nsplit = "train"\n[[mesh]]\npath = "flat.obj"\n')
    else:
        if case == "absurd size":
            meshes = {"floor.obj": ground(6e6)}
        recipe = write_recipe(tmp_path, "bad", "train", meshes)
    if camera:
        recipe.write_text(recipe.read_text() + f"[[camera]]\norigin = {camera[0]}\ntarget = "
                          f"{camera[1]}\n")  # fmt: skip
    if case == "corrupt texture":
        (tmp_path / "tex").mkdir()
        (tmp_path / "tex/bad.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"not a png" * 10)
        extra = ["--textures", tmp_path / "tex"]
    if case.endswith("envmap"):
        image = np.ones((8, 16, 3), np.float32)
        image[2, 3] = -1.0 if case == "negative envmap" else np.nan
        write_exr(tmp_path / "env.exr", image)
        extra, effect = ["--envmap", tmp_path / "env.exr"], "ibl"
    out = tmp_path / "out"
    r = cli("render", "--effect", effect, "--scenes", recipe, "--out", out, *TINY, *extra)
    one_line_error(r, message)
    assert not out.exists() or not any(out.rglob("*"))


def test_an_envmap_that_is_not_2_to_1_gets_a_warning(tmp_path, mi):
    from dsgen.render.environment import load
    from dsgen.scene.envmaps import write_exr

    write_exr(tmp_path / "square.exr", np.ones((8, 8, 3), np.float32))
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert load(tmp_path / "square.exr").shape == (8, 8, 3)
    assert "is 8 x 8, not 2:1" in err.getvalue()


@pytest.mark.parametrize(
    "buffer, value, problem",
    [
        ("mask", 0.5, "mask holds values other than 0 and 1"),
        ("Ds", -1.0, "Ds <= 0 on surface pixels"),
        ("Ns", 2.0, "Ns not unit length"),
        ("AO", 1.5, "AO out of [0, 1]: [0.000, 1.500]"),
    ],
)
def test_verify_applies_each_buffers_schema_rule(buffer, value, problem):
    """The validity rules come from the schema table: one wrong value each is reported."""
    from dsgen.datasets.checks import check_sample

    arrays = {
        "mask": np.ones((4, 4, 1), np.float32),
        "Ds": np.full((4, 4, 1), 2.0, np.float32),
        "Ns": np.tile(np.float32([0, 0, -1]), (4, 4, 1)),
    }
    ao = np.zeros((4, 4, 1), np.float32)
    assert check_sample(arrays, ao, "AO") == []
    target = ao if buffer == "AO" else arrays[buffer]
    target[1, 2] = value
    assert [p for p in check_sample(arrays, ao, "AO") if problem in p] != [], problem


def _edit_manifest(ds: Path, change) -> None:
    meta = json.loads((ds / "dataset.json").read_text())
    change(meta)
    (ds / "dataset.json").write_text(json.dumps(meta))


@pytest.mark.parametrize(
    "case, message",
    [
        ("shard entry without sha256", "needs path, samples and sha256"),
        ("unknown attribute", "dataset.json names unknown attributes ['Qs']"),
        ("no reference", "dataset.json names reference []"),
        ("listed shard missing", "in dataset.json is missing; run `dsgen verify`"),
        ("render.json not json", "render.json' is not valid JSON"),
        ("finalize without a render", "holds no render (no render.json); nothing to finalize"),
        ("finalize of a cut shard", "holds 1 samples, expected 2: damaged"),
        ("cut -aug shard of an interrupted augment", "holds 1 samples, expected 10"),
        ("run config not json", "is not a dsgen run config"),
        ("split dev", "--split 'dev' is not one of 'train', 'val', 'test'"),
        ("baseline --out a file", "is a file; expected a folder"),
        ("preview --out a file", "is a file; expected a folder"),
        ("envmaps --out a file", "is a file; expected a folder"),
        ("stats --out in no folder", "its folder does not exist"),
        ("shade input not an exr", "is not a readable EXR"),
        ("shade output in no folder", "does not exist"),
        ("export in no folder", "--out"),
        ("attributes name nothing", "--attributes ',' names no buffer"),
        ("DSGEN_SCENES not a folder", "is not a folder of scene recipes"),
        ("evaluate data without the inputs", "lacks the network's inputs Ns"),
    ],
)
def test_more_bad_inputs_are_one_line(case, message, ds, trained, recipes, tmp_path, monkeypatch):
    """Every remaining error path: exit 2, one line naming the bad value, no traceback."""
    (tmp_path / "f").write_text("keep")
    render = ("render", "--effect", "ao", "--scenes", recipes, "--out", ds, *TINY)
    if case == "shard entry without sha256":
        _edit_manifest(ds, lambda m: m["shards"][0].pop("sha256"))
        args = ("stats", ds)
    elif case == "unknown attribute":
        _edit_manifest(ds, lambda m: m.__setitem__("attributes", {"Qs": ["Qs"]}))
        args = ("stats", ds)
    elif case == "no reference":
        _edit_manifest(ds, lambda m: m.__setitem__("reference", {}))
        args = ("stats", ds)
    elif case == "listed shard missing":
        (ds / "train/st-000000.tar").unlink()
        args = ("stats", ds)
    elif case == "render.json not json":
        (ds / "render.json").write_text("{")
        args = render
    elif case == "finalize without a render":
        (ds / "render.json").unlink()
        args = (*render, "--finalize")
    elif case == "finalize of a cut shard":
        cut_after_first_sample(ds / "train/st-000000.tar")
        args = (*render, "--finalize")
    elif case == "cut -aug shard of an interrupted augment":
        aug = ds / "train/st-000000-aug.tar"
        shutil.copy(ds / "test/su-000000.tar", aug)  # a complete tar, of the wrong size
        cut_after_first_sample(aug)
        args = ("augment", ds)
    elif case == "run config not json":
        run = tmp_path / "run"
        shutil.copytree(trained, run)
        (run / "config.json").write_text("{garbage")
        args = ("train", ds, "--out", run, "--resume")
    elif case == "split dev":
        args = ("evaluate", trained, ds, "--split", "dev")
    elif case == "baseline --out a file":
        args = ("baseline", ds, "--method", "gtao", "--out", tmp_path / "f")
    elif case == "preview --out a file":
        args = ("preview", ds, "--out", tmp_path / "f")
    elif case == "envmaps --out a file":
        args = ("envmaps", "--out", tmp_path / "f")
    elif case == "stats --out in no folder":
        args = ("stats", ds, "--out", tmp_path / "none/s.json")
    elif case == "shade input not an exr":
        args = ("shade", trained, tmp_path / "f", "--out", tmp_path / "o.exr")
    elif case == "shade output in no folder":
        ((_, members),) = list(read_samples(ds / "test/su-000000.tar"))[:1]
        (tmp_path / "a.exr").write_bytes(members["attrs.exr"])
        args = ("shade", trained, tmp_path / "a.exr", "--out", tmp_path / "none/o.exr")
    elif case == "export in no folder":
        args = ("export", trained, "--out", tmp_path / "none/x.onnx")
    elif case == "attributes name nothing":
        args = (*render[: -len(TINY)], *TINY, "--attributes", ",")
        args = [a if a != ds else tmp_path / "new" for a in args]
    elif case == "DSGEN_SCENES not a folder":
        monkeypatch.setenv("DSGEN_SCENES", str(tmp_path / "f"))
        args = ("scenes", "list")
    elif case == "evaluate data without the inputs":
        few = tmp_path / "few"
        r = cli("render", "--effect", "ao", "--scenes", recipes, "--out", few, *TINY,
                "--attributes", "Ps,Ds")  # fmt: skip
        assert r.exit_code == 0, r.output
        args = ("evaluate", trained, few)
    before = snapshot(ds)
    r = cli(*args)
    one_line_error(r, message, progress=case.startswith("cut -aug"))
    assert "Traceback" not in r.output
    assert snapshot(ds) == before and (tmp_path / "f").read_text() == "keep"
    assert not (tmp_path / "new").exists() and not (tmp_path / "none").exists()
