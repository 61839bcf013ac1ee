"""EXR buffers, tar shards and the schema: round trips, atomic writes, one list of names."""

from __future__ import annotations

import io
import re
import tarfile
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from dsgen.schema import ATTRIBUTES, REFERENCES, get_attribute
from dsgen.storage import exr
from dsgen.storage.shards import DamagedShard, ShardWriter, read_samples, salvage

ROOT = Path(__file__).resolve().parents[2]


def random_buffers(rng, h=7, w=5):
    return {
        b.name: rng.normal(size=(h, w, b.channels)).astype(np.float32) for b in ATTRIBUTES.values()
    }


def test_exr_round_trip_keeps_channels_and_half_precision():
    rng = np.random.default_rng(0)
    arrays = random_buffers(rng)
    buffers = list(ATTRIBUTES.values())
    data = exr.encode(buffers, arrays)
    header = OpenEXR.File(io.BytesIO(data), header_only=True).header()
    names = sorted(c for b in buffers for c in b.exr_channels)
    assert sorted(c.name for c in header["channels"]) == names
    back = exr.decode(buffers, data)
    for b in buffers:
        half = arrays[b.name].astype(np.float16).astype(np.float32)
        np.testing.assert_array_equal(back[b.name], half)  # exactly the half-float values
        assert back[b.name].shape == arrays[b.name].shape
    full = exr.decode(buffers, exr.encode(buffers, arrays, half=False))
    np.testing.assert_array_equal(full["Ps"], arrays["Ps"])


def test_radiance_beyond_half_range_is_stored_in_float32_not_as_infinity():
    """A light source seen directly (L = 1e5) keeps its value; buffers within range stay half,
    and the in-memory rounding of online augmentation matches what the shard holds."""
    L = np.full((4, 4, 3), 0.3, np.float32)
    L[1, 2] = [1.0e5, 7.0e4, 65504.0]
    Ns = np.zeros((4, 4, 3), np.float32) + [0.0, 0.0, -1.0]
    data = exr.encode([ATTRIBUTES["L"], ATTRIBUTES["Ns"]], {"L": L, "Ns": Ns})
    header = OpenEXR.File(io.BytesIO(data), separate_channels=True).channels()
    assert header["L.R"].pixels.dtype == np.float32 and header["Ns.X"].pixels.dtype == np.float16
    out = exr.decode([ATTRIBUTES["L"], ATTRIBUTES["Ns"]], data)
    assert np.isfinite(out["L"]).all() and out["L"][1, 2, 0] == 1.0e5
    assert np.array_equal(out["L"], exr.as_stored(L)) and np.array_equal(
        out["Ns"], exr.as_stored(Ns)
    )
    assert exr.fits_half(np.array([65504.0, -65504.0])) and not exr.fits_half(np.array([65520.0]))


def test_exr_channel_names_follow_schema():
    assert get_attribute("Ps").exr_channels == ["Ps.X", "Ps.Y", "Ps.Z"]
    assert get_attribute("Rdiff").exr_channels == ["Rdiff.R", "Rdiff.G", "Rdiff.B"]
    assert get_attribute("Ds").exr_channels == ["Ds"]
    with pytest.raises(ValueError, match="unknown attribute 'Pz'; known: Ps, Ns"):
        get_attribute("Pz")


def test_exr_rejects_wrong_channel_count():
    with pytest.raises(ValueError, match="Ps: expected 3 channels, got 2"):
        exr.encode([get_attribute("Ps")], {"Ps": np.zeros((2, 2, 2))})


def test_schema_is_the_only_list_of_channel_names():
    """No module but schema.py spells an EXR channel name like 'Ps.X' or 'Rdiff.R'."""
    names = {
        c for b in (*ATTRIBUTES.values(), *REFERENCES.values()) for c in b.exr_channels if "." in c
    }
    pattern = re.compile("|".join(re.escape(f'"{n}"') for n in names))
    offenders = [
        str(p.relative_to(ROOT))
        for p in (ROOT / "src").rglob("*.py")
        if p.name != "schema.py" and pattern.search(p.read_text())
    ]
    assert offenders == []


def test_shard_is_renamed_only_when_complete(tmp_path):
    path = tmp_path / "train" / "s-000000.tar"
    with pytest.raises(RuntimeError, match="boom"):
        with ShardWriter(path) as w:
            w.write("s-000000", {"json": b"{}"})
            raise RuntimeError("boom")
    assert not path.exists() and not list(path.parent.glob("*.tmp"))
    with ShardWriter(path) as w:
        w.write("s-000000", {"attrs.exr": b"a", "json": b"{}"})
        w.write("s-000001", {"attrs.exr": b"b", "json": b"{}"})
        assert not path.exists()  # still under its temporary name
    assert [k for k, _ in read_samples(path)] == ["s-000000", "s-000001"]
    with tarfile.open(path) as tar:
        assert tar.getnames() == [
            "s-000000.attrs.exr",
            "s-000000.json",
            "s-000001.attrs.exr",
            "s-000001.json",
        ]


def test_same_members_give_same_shard_bytes(tmp_path):
    for name in ("a.tar", "b.tar"):
        with ShardWriter(tmp_path / name) as w:
            w.write("k-000000", {"json": b'{"x": 1}'})
    assert (tmp_path / "a.tar").read_bytes() == (tmp_path / "b.tar").read_bytes()


def test_sample_keys_cannot_break_member_names(tmp_path):
    with pytest.raises(ValueError, match="must not contain"):
        with ShardWriter(tmp_path / "x.tar") as w:
            w.write("a.b", {"json": b"{}"})


def test_a_shard_with_a_folder_member_is_damaged_not_a_crash(tmp_path):
    """A tar member that is no file (no shard holds one) is damage: read_samples names the
    shard, salvage keeps the samples before it."""
    path = tmp_path / "x.tar"
    with ShardWriter(path) as w:
        w.write("k-000000", {"json": b"{}"})
    with tarfile.open(path, "a") as tar:
        folder = tarfile.TarInfo("k-000001")
        folder.type = tarfile.DIRTYPE
        tar.addfile(folder)
    with pytest.raises(DamagedShard, match="is not a file"):
        list(read_samples(path))
    assert salvage(path) == [("k-000000", {"json": b"{}"})]
