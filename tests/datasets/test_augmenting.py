"""Augmenting data sets (`datasets/augmenting.py`, checks, statistics, merging): baked samples
equal online transforms, env flips are refused, augment resumes after a kill, verify finds damage,
stats and merge."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dsgen import augment
from dsgen.sample import decode
from dsgen.storage.shards import read_samples, sha256
from tests.helpers import ball, crate_recipe, ground, tiny, write_recipe


@pytest.fixture(scope="module")
def recipe(tmp_path_factory):
    return crate_recipe(tmp_path_factory.mktemp("aug"))


def test_online_transform_equals_the_baked_sample(recipe, tmp_path, mi):
    from dsgen.datasets.augmenting import augment_dataset
    from dsgen.pipeline.run import render_dataset

    cfg = tiny(recipe, "ao", views=2, attributes="all")
    render_dataset(cfg, tmp_path / "ds", show_progress=False)
    augment_dataset(tmp_path / "ds", show_progress=False)
    base = dict(read_samples(tmp_path / "ds/train/aug-000000.tar"))
    baked = dict(read_samples(tmp_path / "ds/train/aug-000000-aug.tar"))
    assert sorted(baked) == sorted(f"{k}-{t}" for k in base for t in augment.PAPER_SIX[1:])
    for key, members in base.items():
        arrays, ref, meta = decode(members)
        for name in augment.PAPER_SIX[1:]:
            online, info = augment.transform({**arrays, "AO": ref}, meta, name)
            b_arrays, b_ref, b_meta = decode(baked[f"{key}-{name}"])
            for k, v in b_arrays.items():
                np.testing.assert_array_equal(online[k], v)
            np.testing.assert_array_equal(online["AO"], b_ref)
            assert b_meta["source"] == key and b_meta["camera"] == info["camera"]


def test_flips_of_baked_environments_are_refused(recipe, tmp_path, mi):
    from dsgen.datasets.augmenting import augment_dataset
    from dsgen.pipeline.run import render_dataset

    render_dataset(tiny(recipe, "ibl"), tmp_path / "ibl", show_progress=False)
    with pytest.raises(ValueError, match="bakes a fixed environment map: flips"):
        augment_dataset(tmp_path / "ibl", show_progress=False)
    meta = augment_dataset(
        tmp_path / "ibl", transforms=("id", "rot90", "rot180", "rot270"), show_progress=False
    )
    assert meta.samples["train"] == 4 and not meta.augmentation.allow_env_flips
    meta = augment_dataset(
        tmp_path / "ibl",
        tmp_path / "ibl8",
        augment.ALL_EIGHT,
        allow_env_flips=True,
        show_progress=False,
    )
    assert meta.augmentation.allow_env_flips and meta.samples["train"] == 8


def dataset_with_shards(recipe, out: Path, views: int = 12):
    from dsgen.pipeline.run import render_dataset

    cfg = tiny(recipe, "ao", views=views, val_fraction=0.25, res=24, shard_size=1)
    render_dataset(cfg, out, show_progress=False)


@pytest.mark.heavy
def test_augment_killed_and_rerun_equals_an_uninterrupted_run(recipe, tmp_path, mi):
    dataset_with_shards(recipe, tmp_path / "a")
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    cmd = [sys.executable, "-m", "dsgen", "augment", str(tmp_path / "a"), "--all8"]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "DRJIT_NUM_THREADS": "1"},
    )
    deadline = time.time() + 60
    while time.time() < deadline and not list((tmp_path / "a").rglob("*-aug.tar")):
        time.sleep(0.01)
    proc.kill()
    proc.wait()
    done = len(list((tmp_path / "a").rglob("*-aug.tar")))
    assert 0 < done < 12, done  # killed in the middle
    subprocess.run(cmd, check=True, capture_output=True)
    subprocess.run(
        [sys.executable, "-m", "dsgen", "augment", str(tmp_path / "b"), "--all8"],
        check=True,
        capture_output=True,
    )
    a = {p.relative_to(tmp_path / "a"): p.read_bytes() for p in (tmp_path / "a").rglob("*.tar")}
    b = {p.relative_to(tmp_path / "b"): p.read_bytes() for p in (tmp_path / "b").rglob("*.tar")}
    assert a == b and len(a) == 24
    assert not list((tmp_path / "a").rglob("*.tmp"))
    ma = json.loads((tmp_path / "a/dataset.json").read_text())
    assert ma["samples"] == {"train": 9 * 8, "val": 3 * 8, "test": 0}


def test_verify_finds_damage(recipe, tmp_path, mi):
    from typer.testing import CliRunner

    from dsgen.cli import app
    from dsgen.datasets.checks import verify
    from dsgen.storage import exr
    from dsgen.storage.shards import ShardWriter

    dataset_with_shards(recipe, tmp_path / "ok", views=4)
    assert verify(tmp_path / "ok", show_progress=False) == []
    result = CliRunner().invoke(app, ["verify", str(tmp_path / "ok")])
    assert result.exit_code == 0 and "ok" in result.output

    # A flipped byte.
    shutil.copytree(tmp_path / "ok", tmp_path / "byte")
    shard = tmp_path / "byte/train/aug-000001.tar"
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    problems = verify(tmp_path / "byte", show_progress=False)
    assert any("train/aug-000001.tar: sha256 differs" in p for p in problems)
    result = CliRunner().invoke(app, ["verify", str(tmp_path / "byte")])
    assert result.exit_code == 1

    # A NaN planted in one channel, the checksum updated so that only the values are wrong.
    shutil.copytree(tmp_path / "ok", tmp_path / "nan")
    shard = tmp_path / "nan/train/aug-000000.tar"
    ((key, members),) = list(read_samples(shard))
    arrays, ref, meta = decode(members)
    arrays["Ns"][3, 4, 1] = np.nan
    from dsgen.schema import ATTRIBUTES

    attrs = [ATTRIBUTES[n] for n in meta["attributes"]]
    members["attrs.exr"] = exr.encode(attrs, arrays)
    shard.unlink()
    with ShardWriter(shard) as w:
        w.write(key, members)
    meta_ds = json.loads((tmp_path / "nan/dataset.json").read_text())
    for e in meta_ds["shards"]:
        if e["path"] == "train/aug-000000.tar":
            e["sha256"] = sha256(shard)
    (tmp_path / "nan/dataset.json").write_text(json.dumps(meta_ds))
    assert verify(tmp_path / "nan", show_progress=False) == [f"{key}: Ns has 1 NaN/Inf values"]

    # A missing shard, and a base image in two splits.
    shutil.copytree(tmp_path / "ok", tmp_path / "gone")
    (tmp_path / "gone/train/aug-000002.tar").unlink()
    shutil.copy(tmp_path / "gone/train/aug-000000.tar", tmp_path / "gone/val/aug-000000.tar")
    meta_ds = json.loads((tmp_path / "gone/dataset.json").read_text())
    meta_ds["shards"].append(
        {
            "path": "val/aug-000000.tar",
            "samples": 1,
            "sha256": sha256(tmp_path / "gone/val/aug-000000.tar"),
        }
    )
    (tmp_path / "gone/dataset.json").write_text(json.dumps(meta_ds))
    problems = verify(tmp_path / "gone", show_progress=False)
    assert "train/aug-000002.tar: missing shard" in problems
    assert "aug-000000: base image in several splits (train, val)" in problems


@pytest.mark.heavy
def test_stats_and_merge(recipe, tmp_path, mi):
    from dsgen.datasets.merging import merge
    from dsgen.datasets.statistics import stats
    from dsgen.pipeline.run import render_dataset

    dataset_with_shards(recipe, tmp_path / "x", views=4)
    table = stats(tmp_path / "x", show_progress=False)
    assert table["train"]["Ps.Z"]["min"] > 0 and table["train"]["mask"]["min"] == 1.0
    assert table["train"]["Y"]["min"] >= 0 and table["train"]["Y"]["max"] <= 1  # AO
    s = table["train"]["Ns.X"]
    assert s["min"] <= s["p1"] <= s["p50"] <= s["p99"] <= s["max"]
    with pytest.raises(ValueError, match="sample key 'aug-000000' is in both"):
        merge([tmp_path / "x", tmp_path / "x"], tmp_path / "xx")
    cfg = tiny(recipe, "ao", views=4, val_fraction=0.25, res=24, shard_size=1, seed=9)
    render_dataset(cfg, tmp_path / "y", show_progress=False)
    with pytest.raises(ValueError, match="sample key"):
        merge([tmp_path / "x", tmp_path / "y"], tmp_path / "xy")  # same scene, same view keys
    render_dataset(tiny(recipe, "dof", views=2, res=24), tmp_path / "d", show_progress=False)
    with pytest.raises(ValueError, match="its effect 'dof' differs"):
        merge([tmp_path / "x", tmp_path / "d"], tmp_path / "xd")


@pytest.mark.heavy
def test_merge_of_two_scenes_copies_every_shard_and_verifies(recipe, tmp_path, mi):
    """The success path: two data sets of one effect and layout but different scenes merge into
    one whose shards are the inputs' bytes, whose counts and scenes are the sums, and which
    `verify` finds healthy."""
    from dsgen.datasets.checks import verify
    from dsgen.datasets.merging import merge
    from dsgen.pipeline.run import render_dataset
    from dsgen.storage import manifest

    dataset_with_shards(recipe, tmp_path / "x", views=4)
    other = write_recipe(
        tmp_path, "other", "train", {"g.obj": ground(), "b.ply": ball(0.5, [0, 0.5, 0])}
    )
    cfg = tiny(other, "ao", views=4, val_fraction=0.25, res=24, shard_size=2)
    render_dataset(cfg, tmp_path / "y", show_progress=False)
    meta = merge([tmp_path / "x", tmp_path / "y"], tmp_path / "xy")
    x, y = manifest.read(tmp_path / "x"), manifest.read(tmp_path / "y")
    assert meta.samples == {s: x.samples[s] + y.samples[s] for s in x.samples}
    assert meta.scenes["train"] == ["aug", "other"] and meta.scenes["val"] == ["aug", "other"]
    assert len(meta.shards) == len(x.shards) + len(y.shards)
    sources = {e.sha256: e for m in (x, y) for e in m.shards}
    for entry in meta.shards:
        assert entry.sha256 in sources
        assert sha256(tmp_path / "xy" / entry.path) == entry.sha256
        assert entry.samples == sources[entry.sha256].samples
    keys = [k for e in meta.shards for k, _ in read_samples(tmp_path / "xy" / e.path)]
    assert len(keys) == len(set(keys)) == sum(meta.samples.values())
    assert [m["path"] for m in meta.merged_from] == ["../x", "../y"]  # moves with them
    assert verify(tmp_path / "xy", show_progress=False) == []
