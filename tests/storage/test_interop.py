"""Files every standard tool reads right: each effect's freshly rendered shard opened with OpenCV,
pyexr, OpenEXR's grouped (RGBA) channels and webdataset gives dsgen's own values; format-1 data
sets are refused with the way out, and `dsgen upgrade` converts them losslessly."""

from __future__ import annotations

import io
import json
import os
import shutil
import tarfile
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from dsgen.cli import app
from dsgen.effects import RENDERED
from dsgen.sample import decode
from dsgen.schema import ATTRIBUTES, REFERENCES
from dsgen.storage import exr
from dsgen.storage.shards import read_samples
from tests.helpers import tiny

pytestmark = pytest.mark.heavy  # its module fixture renders a shard of every effect

os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")  # before cv2 loads: its EXR reader is off
FORMAT1 = Path(__file__).parents[1] / "data" / "format1"
"""Data sets written by dsgen before format 2 (ao augmented in place, dof, mb; 16 x 16)."""
COLOUR_LETTERS = {"R", "G", "B", "A", "Y"}


@pytest.fixture(scope="module")
def shards(tmp_path_factory, mi):
    """One train sample of every effect with all its buffers: (a folder holding each of its
    members as a file, its key, its members); the data set is the folder's grandparent's
    `<effect>`."""
    from dsgen.pipeline.run import render_dataset

    root = tmp_path_factory.mktemp("interop")
    out = {}
    for name in RENDERED:
        params = {"moving": "1", "length": "6"} if name == "mb" else {}
        cfg = tiny(("courtyard",), name, res=20, attributes="all", params=params)
        render_dataset(cfg, root / name, show_progress=False)
        ((key, members),) = list(read_samples(root / name / "train" / "courtyard-000000.tar"))
        files = root / "members" / name
        files.mkdir(parents=True)
        for ext, data in members.items():
            (files / f"{key}.{ext}").write_bytes(data)
        out[name] = (files, key, members)
    return out


@pytest.mark.parametrize("effect", sorted(RENDERED))
def test_opencv_reads_every_reference_as_its_image(shards, effect):
    import cv2

    folder, key, members = shards[effect]
    _, reference, meta = decode(members)
    image = cv2.imread(str(folder / f"{key}.ref.exr"), cv2.IMREAD_UNCHANGED)
    assert image is not None, "OpenCV could not read the reference"
    if REFERENCES[meta["reference"]].channels == 1:  # AO: one grey channel, Y
        np.testing.assert_array_equal(image, reference[..., 0])
    else:  # OpenCV gives BGR
        np.testing.assert_array_equal(image[..., ::-1], reference)
    assert reference.max() > 0


@pytest.mark.parametrize("effect", sorted(RENDERED))
def test_pyexr_and_openexr_channel_groups_read_every_buffer_right(shards, effect):
    """pyexr reads each attribute as its layer (X Y Z, R G B in order); OpenEXR's grouping sees
    colour layers as RGB and the reference as the image; no attribute channel is a bare colour
    letter or an alpha, so RGBA readers take nothing for colour that is not."""
    import OpenEXR
    import pyexr

    folder, key, members = shards[effect]
    arrays, reference, meta = decode(members)
    attrs = pyexr.open(str(folder / f"{key}.attrs.exr"))
    for name, a in arrays.items():
        got = attrs.get(name)
        np.testing.assert_array_equal(got.astype(np.float32), a, err_msg=name)
    names = attrs.channels
    assert not COLOUR_LETTERS & set(names), names
    assert not [c for c in names if c.endswith(".A")], names
    groups = OpenEXR.File(str(folder / f"{key}.attrs.exr")).channels()
    for name in arrays:
        if ATTRIBUTES[name].colour:
            np.testing.assert_array_equal(groups[name].pixels.astype(np.float32), arrays[name])
    ref = OpenEXR.File(str(folder / f"{key}.ref.exr")).channels()
    whole = ref["Y"].pixels[..., None] if "Y" in ref else ref["RGB"].pixels
    np.testing.assert_array_equal(whole.astype(np.float32), reference)
    ref_pyexr = pyexr.read(str(folder / f"{key}.ref.exr"))
    np.testing.assert_array_equal(ref_pyexr.astype(np.float32), reference)


def test_motion_is_direction_and_length_by_name(shards):
    """F's components are words: pyexr no longer swaps them, RGBA readers see no alpha."""
    import pyexr

    folder, key, members = shards["mb"]
    arrays, _, _ = decode(members)
    f = pyexr.open(str(folder / f"{key}.attrs.exr"))
    assert {"F.dir", "F.len"} <= set(f.channels)
    np.testing.assert_array_equal(f.get("F.dir")[..., 0], arrays["F"][..., 0])
    np.testing.assert_array_equal(f.get("F.len")[..., 0], arrays["F"][..., 1])
    assert arrays["F"][..., 1].max() > 0 and arrays["F"][..., 0].max() < np.pi


def test_webdataset_iterates_base_and_augmented_samples_with_the_same_json_keys(shards, tmp_path):
    """Every sample's json has the same keys (base images carry `augmentation` id and their own
    key as `source`), so a loader that fixes its schema from the first sample drops nothing."""
    import webdataset as wds

    from dsgen.datasets.augmenting import augment_dataset

    ds = tmp_path / "ao"
    shutil.copytree(shards["ao"][0].parents[1] / "ao", ds)
    augment_dataset(ds, show_progress=False)
    urls = sorted(str(p) for p in (ds / "train").glob("*.tar"))
    rows = list(wds.WebDataset(urls, shardshuffle=False))
    assert len(rows) == 6 and all({"attrs.exr", "ref.exr", "json"} <= r.keys() for r in rows)
    metas = [json.loads(r["json"]) for r in rows]
    assert len({tuple(sorted(m)) for m in metas}) == 1
    assert {m["augmentation"]["transform"] for m in metas} == {
        "id",
        "rot90",
        "rot180",
        "rot270",
        "flip-h",
        "flip-v",
    }
    assert {m["source"] for m in metas} == {"courtyard-000000"}
    for r, m in zip(rows, metas, strict=True):
        ref = exr.decode([REFERENCES["AO"]], r["ref.exr"])["AO"]
        assert ref.shape[:2] == (m["camera"]["height"], m["camera"]["width"])


def test_a_sample_names_its_recipe_the_same_on_every_machine(shards):
    """The recipe by name, path relative to the scenes folder and sha256: no machine path."""
    import hashlib

    from dsgen.scene.recipe import builtin_dir

    _, _, members = shards["ao"]
    meta = json.loads(members["json"])
    recipe = meta["recipe"]
    assert recipe["name"] == "courtyard" and recipe["path"] == "courtyard.toml"
    want = hashlib.sha256((builtin_dir() / "courtyard.toml").read_bytes()).hexdigest()
    assert recipe["sha256"] == want
    text = members["json"].decode()
    assert str(builtin_dir()) not in text and "scene_source" not in text


def copy_format1(tmp_path: Path, effect: str) -> Path:
    out = tmp_path / effect
    shutil.copytree(FORMAT1 / effect, out)
    return out


def tree(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.mark.parametrize(
    "args",
    [
        ("verify", "{ds}"),
        ("stats", "{ds}"),
        ("augment", "{ds}"),
        ("preview", "{ds}", "--out", "{tmp}/pv"),
        ("train", "{ds}", "--out", "{tmp}/run", "--steps", "1"),
    ],  # fmt: skip
)
def test_format1_data_is_refused_with_the_upgrade_command(tmp_path, args):
    ds = copy_format1(tmp_path, "ao")
    before = tree(ds)
    argv = [a.format(ds=ds, tmp=tmp_path) for a in args]
    result = CliRunner().invoke(app, argv)
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and f"dsgen upgrade {ds}" in lines[0] and "format 1" in lines[0]
    assert tree(ds) == before and not (tmp_path / "run").exists()


def old_values(ds: Path) -> dict[str, tuple]:
    """Every sample of a format-1 data set decoded under format 1's channel names."""
    from dsgen.datasets.upgrade import FORMAT_1

    out = {}
    for shard in sorted(ds.glob("*/*.tar")):
        for key, members in read_samples(shard):
            meta = json.loads(members["json"])
            attrs = [FORMAT_1.get(n, ATTRIBUTES[n]) for n in meta["attributes"]]
            ref = FORMAT_1.get(meta["reference"], REFERENCES[meta["reference"]])
            out[key] = (exr.decode(attrs, members["attrs.exr"]),
                        exr.decode([ref], members["ref.exr"])[ref.name], meta)  # fmt: skip
    return out


@pytest.mark.parametrize("effect", ["ao", "dof", "mb"])
def test_upgrade_converts_format1_losslessly(tmp_path, effect, mi):
    """Same values bit for bit under the new names, the keys every sample now has, a healthy
    data set that every command reads; a second run has nothing to do."""
    from dsgen.datasets.checks import verify
    from dsgen.storage import manifest

    ds = copy_format1(tmp_path, effect)
    want = old_values(ds)
    result = CliRunner().invoke(app, ["upgrade", str(ds)])
    assert result.exit_code == 0, result.output
    assert "format 1 -> 2" in result.output
    meta = manifest.read(ds)
    assert meta.format == 2 and not (ds / "upgrade.json").exists()
    assert json.loads((ds / "render.json").read_text())["format"] == 2
    assert verify(ds, show_progress=False) == []
    keys = set()
    for shard in sorted(ds.glob("*/*.tar")):
        for key, members in read_samples(shard):
            arrays, reference, info = decode(members)
            old_arrays, old_ref, old_meta = want[key]
            for name, a in old_arrays.items():
                np.testing.assert_array_equal(arrays[name], a, err_msg=f"{key} {name}")
            np.testing.assert_array_equal(reference, old_ref)
            assert info["recipe"]["name"] == old_meta["scene"] and "scene_source" not in info
            assert info["source"] == old_meta.get("source", key)
            keys.add(tuple(sorted(info)))
    assert len(keys) == 1
    assert set(meta.reference) == {"AO" if effect == "ao" else "RGB"}
    assert all("A" not in c.split(".")[-1] for cs in meta.attributes.values() for c in cs)
    again = CliRunner().invoke(app, ["upgrade", str(ds)])
    assert again.exit_code == 0 and "already" in again.output


def test_an_interrupted_upgrade_resumes_to_the_same_bytes(tmp_path, monkeypatch):
    """Stopped after its first shard (the new checksum recorded, the shard renamed), a rerun
    converts the rest and ends with the bytes of an uninterrupted upgrade."""
    from dsgen.datasets import upgrade
    from dsgen.stopping import Interrupted

    whole = copy_format1(tmp_path / "a", "ao")
    upgrade.upgrade(whole, show_progress=False)
    ds = copy_format1(tmp_path / "b", "ao")
    shards = []
    real = upgrade.convert_sample

    def stop_after_one_shard(key, members, where):
        if where not in shards:
            shards.append(where)
        if len(shards) > 1:
            raise KeyboardInterrupt
        return real(key, members, where)

    monkeypatch.setattr(upgrade, "convert_sample", stop_after_one_shard)
    with pytest.raises(Interrupted, match="1 of 4 shards converted; rerun to finish"):
        upgrade.upgrade(ds, show_progress=False)
    assert (ds / "upgrade.json").exists() and json.loads((ds / "dataset.json").read_text()).get(
        "format"
    ) is None
    monkeypatch.setattr(upgrade, "convert_sample", real)
    found, converted = upgrade.upgrade(ds, show_progress=False)
    assert (
        found == 1
        and converted == len(json.loads((FORMAT1 / "ao/dataset.json").read_text())["shards"]) - 1
    )
    assert tree(ds) == tree(whole)


def test_upgrade_refuses_a_damaged_shard_and_writes_nothing(tmp_path):
    ds = copy_format1(tmp_path, "dof")
    shard = ds / "train" / "courtyard-000000.tar"
    with tarfile.open(shard) as t:
        members = [(m, t.extractfile(m).read()) for m in t.getmembers()]
    out = io.BytesIO()
    with tarfile.open(fileobj=out, mode="w", format=tarfile.USTAR_FORMAT) as t:
        for m, data in members:
            if m.name.endswith(".json"):
                data = data.replace(b'"spp": 2', b'"spp": 3')
            t.addfile(m, io.BytesIO(data))
    shard.write_bytes(out.getvalue())
    before = tree(ds)
    result = CliRunner().invoke(app, ["upgrade", str(ds)])
    assert result.exit_code == 2 and "differs from dataset.json" in result.output
    assert tree(ds) == before


def test_a_data_set_from_a_newer_dsgen_is_refused_by_readers_and_upgrade(tmp_path):
    ds = copy_format1(tmp_path, "dof")
    meta = json.loads((ds / "dataset.json").read_text())
    (ds / "dataset.json").write_text(json.dumps({**meta, "format": 3}))
    before = tree(ds)
    for args in (("verify", ds), ("upgrade", ds)):
        result = CliRunner().invoke(app, [str(a) for a in args])
        assert result.exit_code == 2, result.output
        assert "format 3" in result.output and "use a newer dsgen" in result.output
        assert len(result.output.strip().splitlines()) == 1
    assert tree(ds) == before


# ---------------------------------------------------------------- Hugging Face datasets


def test_hugging_face_load_dataset_reads_a_data_set_folder_as_written(tmp_path, mi):
    """`datasets.load_dataset(DATA)` on the folder itself: the card's configs map train, val and
    test shards to train, validation and test (the timing json beside them is not data), one row
    per sample with the members as the shards hold them."""
    import datasets

    from dsgen.pipeline.run import render_dataset
    from dsgen.storage import manifest

    scenes = ("courtyard", "temple")
    cfg = tiny(scenes, "ao", views=4, test_views=2, val_fraction=0.25, shard_size=2)
    render_dataset(cfg, tmp_path / "ao", show_progress=False)
    assert list((tmp_path / "ao/timing").rglob("*.json"))
    got = datasets.load_dataset(str(tmp_path / "ao"), cache_dir=str(tmp_path / "hf"))
    samples = manifest.read(tmp_path / "ao").samples
    assert {k: v.num_rows for k, v in got.items()} == {
        "train": samples["train"], "validation": samples["val"], "test": samples["test"],
    }  # fmt: skip
    row = got["test"][0]
    assert {"attrs.exr", "ref.exr", "json"} <= row.keys()
    ((key, members),) = [
        (k, m) for k, m in read_samples(next((tmp_path / "ao/test").glob("*.tar")))
        if k == row["__key__"]
    ]  # fmt: skip
    assert row["ref.exr"] == members["ref.exr"]
    # A data set from before cards: `dsgen upgrade` writes its card, nothing else.
    (tmp_path / "ao/README.md").unlink()
    kept = {p: p.read_bytes() for p in (tmp_path / "ao").rglob("*") if p.is_file()}
    r = CliRunner().invoke(app, ["upgrade", str(tmp_path / "ao")])
    assert r.exit_code == 0 and "shards and manifest kept" in r.output, r.output
    assert {p: p.read_bytes() for p in kept} == kept and (tmp_path / "ao/README.md").is_file()


def test_opencv_cannot_read_attribute_files_as_the_docs_say(shards):
    """The docs promise OpenCV only the references: a many-layer attrs.exr is None to it."""
    import cv2

    folder, key, _ = shards["ao"]
    assert cv2.imread(str(folder / f"{key}.attrs.exr"), cv2.IMREAD_UNCHANGED) is None
