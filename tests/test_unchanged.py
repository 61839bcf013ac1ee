"""Behaviour unchanged by the house moves: this tree and the last revision before them render,
augment and train the same small sets to the same bytes, side by side on this machine, and this
tree reads the data sets and run folders that revision wrote."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest
import torch

# two source trees render, augment and train: a check of the house moves, run with -m slow
pytestmark = [pytest.mark.heavy, pytest.mark.slow]

BEFORE = "6ccbfa1f28a04c7cc7ab03f6392a006f1cd2fbbe"
"""The last revision before datasets/, learn/ and assess/ (and the typed manifest) existed."""
ROOT = Path(__file__).resolve().parents[1]

RENDER = ["--views", "3", "--test-views", "2", "--val-fraction", "0.34", "--res", "16"]
RENDER += ["--spp", "4", "--test-spp", "4", "--shard-size", "2", "--scenes", "room,temple"]
SETS = {  # an effect at its defaults, and effects with non-default parameters
    "ao": ["--effect", "ao", "--ao-radius", "0.7", "--ao-weighting", "uniform"],
    "gi": ["--effect", "gi", "--gi-radius", "2.5", "--sampler", "independent"],
    "dof": ["--effect", "dof", "--attributes", "all"],
}
TRAIN = ["--steps", "6", "--batch-size", "2", "--crop", "8", "--val-every", "3"]
TRAIN += ["--checkpoint-every", "3", "--cache-mb", "0", "--threads", "1", "--device", "cpu"]


def checkout(tmp: Path) -> Path:
    """The source of BEFORE (src, scenes, textures) in `tmp`, from this clone's history."""
    git = shutil.which("git")
    if git is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git clone of dsgen with its history")
    found = subprocess.run([git, "-C", ROOT, "cat-file", "-t", BEFORE], capture_output=True)
    if found.returncode != 0:
        pytest.skip(f"this clone lacks revision {BEFORE[:7]} (a shallow clone?)")
    archive = subprocess.run(
        [git, "-C", ROOT, "archive", BEFORE, "src", "scenes", "textures"],
        capture_output=True,
        check=True,
    )
    (tmp / "before.tar").write_bytes(archive.stdout)
    with tarfile.open(tmp / "before.tar") as tar:
        tar.extractall(tmp / "before", filter="data")
    return tmp / "before" / "src"


def dsgen(src: Path, *args) -> subprocess.CompletedProcess:
    """`python -m dsgen ARGS` with the package imported from `src`."""
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "dsgen", *map(str, args)], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, f"{src}: dsgen {' '.join(map(str, args))}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def trees(tmp_path_factory) -> dict[str, Path]:
    """Each data set, its augmented copy and a run on it, written by BEFORE and by this tree."""
    tmp = tmp_path_factory.mktemp("unchanged")
    sources = {"before": checkout(tmp), "now": ROOT / "src"}
    for who, src in sources.items():
        where = subprocess.run(
            [sys.executable, "-c", "import dsgen; print(dsgen.__file__)"],
            env={**os.environ, "PYTHONPATH": str(src)},
            capture_output=True,
            text=True,
            check=True,
        )
        assert Path(where.stdout.strip()).is_relative_to(src), (who, where.stdout)
        out = tmp / "out" / who
        for name, flags in SETS.items():
            dsgen(src, "render", *flags, *RENDER, "--out", out / name)
        dsgen(src, "augment", out / "ao", "--out", out / "ao-aug")
        dsgen(src, "train", out / "ao-aug", "--out", out / "run", *TRAIN)
    return {who: tmp / "out" / who for who in sources}


def shards(folder: Path) -> dict[str, tuple[str, int]]:
    meta = json.loads((folder / "dataset.json").read_text())
    return {e["path"]: (e["sha256"], e["samples"]) for e in meta["shards"]}


@pytest.mark.parametrize("name", [*SETS, "ao-aug"])
def test_render_and_augment_write_the_same_shards_as_before(trees, name):
    before, now = shards(trees["before"] / name), shards(trees["now"] / name)
    assert before and before == now
    old = json.loads((trees["before"] / name / "dataset.json").read_text())
    new = json.loads((trees["now"] / name / "dataset.json").read_text())
    for key in ("format", "effect", "resolution", "spp", "sampler", "attributes", "reference"):
        assert old[key] == new[key], key
    assert old["config"]["params"] == new["config"]["params"]


def test_training_gives_the_same_weights_and_losses_as_before(trees):
    before, now = (torch.load(trees[w] / "run" / "checkpoint.pt", weights_only=True) for w in trees)
    assert before["step"] == now["step"] == 6
    for part in ("model", "optimiser"):
        assert_equal(before[part], now[part], part)
    assert losses(trees["before"] / "run") == losses(trees["now"] / "run") != []


def losses(run: Path) -> list[tuple[int, str, float]]:
    rows = map(json.loads, (run / "metrics.jsonl").read_text().splitlines())
    return [(r["step"], r["split"], r["loss"]) for r in rows if "loss" in r]


def assert_equal(a, b, where: str = "") -> None:
    """Nested state dicts equal, tensors bit for bit."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_equal(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_equal(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


def test_this_tree_reads_what_before_wrote(trees, tmp_path):
    before, src = trees["before"], ROOT / "src"
    for name in (*SETS, "ao-aug"):
        dsgen(src, "verify", before / name)
    dsgen(src, "stats", before / "ao-aug")
    run = tmp_path / "run"
    shutil.copytree(before / "run", run)
    dsgen(src, "train", before / "ao-aug", "--out", run, *TRAIN[:1], "9", *TRAIN[2:], "--resume")
    assert torch.load(run / "checkpoint.pt", weights_only=True)["step"] == 9
    dsgen(src, "evaluate", run, before / "ao-aug", "--split", "test", "--device", "cpu")
    dsgen(src, "report", run)
