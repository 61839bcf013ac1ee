"""The typed manifest (read once, validated, written back as it was) and the job runner under
every data-set writer (claim, stop, stale temporaries, manifest last)."""

from __future__ import annotations

import json
import shutil
import socket
from pathlib import Path

import pytest

from dsgen.stopping import Interrupted, Stopped
from dsgen.storage import manifest
from dsgen.storage.jobs import Runner
from dsgen.storage.manifest import Augmentation, Manifest, Shard

FORMAT1 = Path(__file__).parents[1] / "data" / "format1"


def minimal(**changes) -> dict:
    data = {
        "format": manifest.FORMAT,
        "effect": "ao",
        "resolution": [32, 16],
        "spp": {"train": 4, "val": 4, "test": 64},
        "attributes": {"Ns": ["Ns.X", "Ns.Y", "Ns.Z"], "mask": ["mask"]},
        "reference": {"AO": ["Y"]},
        "samples": {"train": 3, "val": 0, "test": 1},
        "shards": [
            {"path": "train/a.tar", "samples": 3, "sha256": "0" * 64},
            {"path": "test/b.tar", "samples": 1, "sha256": "1" * 64},
        ],
    }
    return {**data, **changes}


def test_a_manifest_reads_into_types_and_derives_its_counts():
    m = Manifest.from_json(minimal(), "x")
    assert m.resolution == (32, 16) and m.reference_name == "AO"
    assert m.shards[0] == Shard("train/a.tar", 3, "0" * 64) and m.shards[1].split == "test"
    assert m.samples == {"train": 3, "val": 0, "test": 1}
    assert m.split_shards("test") == ["test/b.tar"] and m.split_shards("val") == []
    attrs, ref = m.buffers()
    assert [b.name for b in attrs] == ["Ns", "mask"] and ref.name == "AO"
    assert m.sampler == "independent" and m.params is None and m.augmentation is None


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"effect": 3}, "effect 3 is not a str"),
        ({"resolution": [32]}, "resolution [32]; expected [width, height]"),
        ({"resolution": [32, -1]}, "expected [width, height]"),
        ({"spp": {"train": "many"}}, "spp {'train': 'many'}; expected whole numbers"),
        ({"attributes": {"Qs": ["Qs"]}}, "names unknown attributes ['Qs']"),
        ({"reference": {}}, "names reference []; expected one of"),
        ({"shards": [{"path": "train/a.tar"}]}, "needs path, samples and sha256"),
        ({"shards": [{"path": "../x.tar", "samples": 1, "sha256": ""}]}, "leaves the data set"),
        ({"shards": [{"path": "train/a.tar", "samples": -2, "sha256": ""}]}, "a sample count"),
        ({"augmentation": {"source": "."}}, "expected its transforms"),
    ],
)
def test_a_bad_manifest_is_one_error_naming_the_value(changes, message):
    with pytest.raises(ValueError, match=None) as e:
        Manifest.from_json(minimal(**changes), "ds/dataset.json")
    assert message in str(e.value) and "\n" not in str(e.value)


def test_missing_keys_and_non_objects_are_refused():
    data = minimal()
    del data["shards"], data["effect"]
    with pytest.raises(ValueError, match="lacks effect, shards"):
        Manifest.from_json(data, "x")
    with pytest.raises(ValueError, match="holds list; expected a dsgen manifest"):
        Manifest.from_json([], "x")


@pytest.mark.parametrize("effect", ["ao", "dof", "mb"])
def test_every_stored_manifest_writes_back_as_it_was(effect):
    """Format-1 manifests (older keys, no format) and their unknown keys come back unchanged
    from a read and a write, except for the keys this dsgen always writes."""
    data = json.loads((FORMAT1 / effect / "dataset.json").read_text())
    m = Manifest.from_json(data, "x")
    again = m.to_json()
    assert {k: again[k] for k in data} == data
    assert set(again) - set(data) <= {"format", "sampler", "noise"}
    assert Manifest.from_json(again, "x") == m


def test_unknown_keys_are_kept_and_new_fields_round_trip():
    m = Manifest.from_json(minimal(capture={"sensor": "kinect"}), "x")
    assert m.extra == {"capture": {"sensor": "kinect"}}
    m = m.with_shards(list(m.shards), augmentation=Augmentation(("id", "rot90"), False, "../a"))
    again = Manifest.from_json(json.loads(json.dumps(m.to_json())), "x")
    assert again == m and again.to_json()["capture"] == {"sensor": "kinect"}
    assert list(again.to_json())[:3] == ["format", "effect", "resolution"]


def test_with_shards_sorts_by_split_and_marks_complete():
    m = Manifest.from_json(minimal(complete=False, missing_shards=["val/c.tar"]), "x")
    shards = [Shard("test/z.tar", 2, "a"), Shard("train/b.tar", 1, "b"), Shard("val/a.tar", 1, "c")]
    m = m.with_shards(shards)
    assert [s.path for s in m.shards] == ["train/b.tar", "val/a.tar", "test/z.tar"]
    assert m.complete and m.missing_shards == () and m.samples == {"train": 1, "val": 1, "test": 2}


def test_runner_claims_only_new_empty_or_its_own_folders(tmp_path):
    job = Runner("merge", tmp_path / "out", "merge.json", {"inputs": ["../a"]})
    job.claim()  # new
    job.start()
    assert json.loads((tmp_path / "out" / "merge.json").read_text()) == {"inputs": ["../a"]}
    job.claim()  # its own, interrupted
    again = Runner("merge", tmp_path / "out", "merge.json", {"inputs": [str(tmp_path / "a")]})
    again.claim()  # the same inputs, written absolute
    other = Runner("merge", tmp_path / "out", "merge.json", {"inputs": ["../b"]})
    with pytest.raises(ValueError, match="holds a different merge run"):
        other.claim()
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    with pytest.raises(
        ValueError, match="holds notes.txt but no merge.json: not an output of dsgen merge"
    ):
        Runner("merge", tmp_path / "foreign", "merge.json", {}).claim()
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="is a file; expected a folder"):
        Runner("merge", tmp_path / "file", "merge.json", {}).claim()
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "mine"


def test_runner_turns_a_stop_into_one_line_saying_how_far(tmp_path):
    job = Runner("merge", tmp_path, "merge.json", {})
    for stop in (KeyboardInterrupt(), Stopped(15)):
        with pytest.raises(Interrupted) as e:
            with job.running(10, "samples", 0, False, lambda: "3 of 5 shards copied"):
                raise stop
        assert "3 of 5 shards copied" in str(e.value)
    with pytest.raises(ValueError, match="not a stop"):  # other errors pass through as they are
        with job.running(10, "samples", 0, False, lambda: ""):
            raise ValueError("not a stop")


def test_runner_writes_the_manifest_after_dropping_stale_temporaries(tmp_path):
    host = socket.gethostname()
    stale = tmp_path / "train" / f"a.tar.0123456789ab.999999999@{host}.tmp"  # its writer gone
    stale.parent.mkdir()
    stale.write_bytes(b"x")
    seen: list[list[str]] = []
    m = Manifest.from_json(minimal(), "x")

    def write() -> Manifest:
        seen.append(sorted(p.name for p in tmp_path.rglob("*")))
        return m

    assert Runner("augment", tmp_path, "augment.json", {}).finish(write) is m
    assert seen == [["train"]]


def test_a_stopped_merge_resumes_to_the_same_data_set(tmp_path, monkeypatch):
    """Merge runs on the runner: a stop after its first shard is one line, and the rerun ends
    with the manifest of an uninterrupted merge."""
    from dsgen.datasets import merging

    src = tmp_path / "a"
    shutil.copytree(FORMAT1 / "dof", src)
    from dsgen.datasets.upgrade import upgrade

    upgrade(src, show_progress=False)
    b = tmp_path / "b"
    shutil.copytree(src, b)
    want = merging.merge([src], tmp_path / "want", show_progress=False)
    real, calls = merging.copy_shard, []

    def stop_second(*args):
        calls.append(args)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(merging, "copy_shard", stop_second)
    with pytest.raises(Interrupted, match=r"1 of \d+ shards copied"):
        merging.merge([src], tmp_path / "got", show_progress=False)
    assert not (tmp_path / "got" / "dataset.json").exists()
    monkeypatch.setattr(merging, "copy_shard", real)
    got = merging.merge([src], tmp_path / "got", show_progress=False)
    assert got.shards == want.shards and got.samples == want.samples


def test_a_mistyped_manifest_is_one_line_from_every_command(tmp_path):
    """Through the command line: exit 2, one line naming the bad value, nothing written."""
    from typer.testing import CliRunner

    from dsgen.cli import app

    ds = tmp_path / "ds"
    shutil.copytree(FORMAT1 / "ao", ds)
    data = json.loads((ds / "dataset.json").read_text())
    (ds / "dataset.json").write_text(json.dumps({**data, "resolution": [16]}))
    before = sorted(p.name for p in ds.rglob("*"))
    for args in (["verify", ds], ["stats", ds], ["augment", ds], ["upgrade", ds]):
        result = CliRunner().invoke(app, [str(a) for a in args])
        assert result.exit_code == 2, (args, result.output)
        assert "resolution [16]; expected [width, height]" in result.output
        assert len(result.output.strip().splitlines()) == 1, result.output
    assert sorted(p.name for p in ds.rglob("*")) == before
