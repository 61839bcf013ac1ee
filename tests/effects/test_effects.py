"""The effect table swept: every effect renders a tiny view into a shard that reads back with
exactly the channels its spec declares; parameters parse and fail clearly."""

from __future__ import annotations

import io
import json

import numpy as np
import OpenEXR
import pytest
from typer.testing import CliRunner

from dsgen import sample
from dsgen.cli import app
from dsgen.effects import EFFECTS, RENDERED, get_effect
from dsgen.effects.base import Range, make_params
from dsgen.schema import ATTRIBUTES, REFERENCES
from dsgen.storage.shards import read_samples
from tests.helpers import ball, ground, tiny, write_recipe


@pytest.fixture(scope="module")
def recipe(tmp_path_factory):
    meshes = {
        "floor.obj": ground(),
        "ball0.ply": ball(0.5, [-1.0, 0.5, 0.0]),
        "ball1.ply": ball(0.5, [0.8, 0.5, 0.2]),
    }
    return write_recipe(tmp_path_factory.mktemp("fx"), "fx", "train", meshes)


def exr_channels(data: bytes) -> list[str]:
    return sorted(
        c.name for c in OpenEXR.File(io.BytesIO(data), header_only=True).header()["channels"]
    )


@pytest.mark.heavy
@pytest.mark.parametrize("name", list(RENDERED))
@pytest.mark.parametrize("which", ["inputs", "all"])
def test_every_effect_renders_a_shard_with_its_declared_channels(mi, recipe, tmp_path, name, which):
    from dsgen.pipeline.run import render_dataset

    spec = get_effect(name)
    cfg = tiny(recipe, name, attributes=which)
    report = render_dataset(cfg, tmp_path / name, show_progress=False)
    assert report.manifest.samples["train"] == 1
    ((key, members),) = list(read_samples(tmp_path / name / "train" / "fx-000000.tar"))
    if which == "inputs":
        names = [*spec.inputs, "mask"]
    else:
        names = [
            b for b, buf in ATTRIBUTES.items() if buf.filled_by == "attributes" or b in spec.fills
        ]
    expected = sorted(c for n in names for c in ATTRIBUTES[n].exr_channels)
    assert exr_channels(members["attrs.exr"]) == expected
    assert exr_channels(members["ref.exr"]) == sorted(REFERENCES[spec.reference].exr_channels)
    attrs, ref, meta = sample.decode(members)
    assert ref.shape == (16, 16, REFERENCES[spec.reference].channels)
    assert np.all(np.isfinite(ref)) and ref.min() >= 0 and ref.max() > 0
    assert all(np.all(np.isfinite(a)) for a in attrs.values())
    assert meta["effect"] == name and isinstance(meta["effect_view"], dict)
    assert report.manifest.attributes == {n: tuple(ATTRIBUTES[n].exr_channels) for n in names}


def test_every_effect_declares_a_paper_row():
    rows = {e.name: (e.mono, e.u0, e.levels, e.kernel) for e in EFFECTS.values()}
    assert rows["ao"] == (True, 8, 6, 3) and rows["aa"] == (True, 8, 1, 5)
    assert rows["dof"] == rows["mb"] == rows["sss"] == (True, 16, 5, 3)
    assert rows["multi"] == (False, 16, 5, 3) and rows["gi"] == (True, 16, 5, 3)
    assert rows["ibl"] == (False, 300, 1, 1) and rows["do"] == (False, 16, 5, 3)
    assert {e.name for e in EFFECTS.values() if e.bakes_environment} == {"ibl", "do"}
    for e in EFFECTS.values():
        assert all(n in ATTRIBUTES for n in e.inputs) and e.reference in REFERENCES
        assert all(ATTRIBUTES[n].filled_by == "effect" for n in e.fills)
        assert {n for n in e.inputs if ATTRIBUTES[n].filled_by == "effect"} <= set(e.fills)


def test_params_parse_numbers_and_ranges():
    p = make_params(get_effect("dof"), {"coc": "2:9", "focus": "3.5"})
    assert p.coc == Range(2.0, 9.0) and p.focus == "3.5"
    assert make_params(get_effect("mb"), {"length": "5"}).length == Range(5.0, 5.0)
    with pytest.raises(ValueError, match="has no parameter 'blur'; known: coc, focus"):
        make_params(get_effect("dof"), {"blur": "1"})
    with pytest.raises(ValueError, match="expected a number or a range low:high, got 'wide'"):
        make_params(get_effect("dof"), {"coc": "wide"})
    with pytest.raises(ValueError, match="must have low <= high"):
        make_params(get_effect("dof"), {"coc": "9:2"})


@pytest.mark.parametrize(
    "args, message",
    [
        (["--effect", "dof", "--param", "coc"], "--param expects NAME=VALUE, got 'coc'"),
        (["--effect", "dof", "--param", "blur=3"], "has no parameter 'blur'"),
        (["--effect", "mb", "--param", "times=0"], "times must be >= 1, got 0"),
        (
            ["--effect", "dof", "--ao-radius", "2"],
            "--ao-radius applies to ao, multi, do, not 'dof'",
        ),
        (["--effect", "ao", "--attributes", "Ps,F"], "'F' is not filled by effect 'ao'"),
    ],
)
def test_bad_effect_parameters_fail_with_one_line(recipe, tmp_path, args, message):
    result = CliRunner().invoke(
        app, ["render", *args, "--scenes", str(recipe), "--out", str(tmp_path / "o"), "--res", "16"]
    )
    assert result.exit_code == 2, result.output
    assert message in result.output and len(result.output.strip().splitlines()) == 1


def test_effects_command_lists_every_effect_and_its_parameters():
    result = CliRunner().invoke(app, ["effects"])
    assert result.exit_code == 0
    for name in RENDERED:
        assert f"\n{name} " in "\n" + result.output
    assert "--param coc=0:16" in result.output and "--param radius=1.0" in result.output


def test_environment_map_is_recorded_with_its_checksum(recipe, tmp_path, mi):
    import hashlib

    from dsgen.pipeline.run import render_dataset
    from dsgen.scene import envmaps

    cfg = tiny(recipe, "ibl", params={"envmap": "sky"})
    meta = render_dataset(cfg, tmp_path / "i", show_progress=False).manifest
    path = envmaps.resolve("sky").resolve()
    assert meta.files["envmap"] == {
        "path": str(path),
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
    }
    result = CliRunner().invoke(
        app,
        [
            "render",
            "--effect",
            "do",
            "--envmap",
            "moon",
            "--scenes",
            str(recipe),
            "--out",
            str(tmp_path / "x"),
        ],
    )
    assert result.exit_code == 2 and "environment map 'moon' not found" in result.output
    assert "sky, studio" in result.output


def test_builtin_envmaps_are_what_the_generator_makes(tmp_path):
    from dsgen.scene import envmaps

    for path in envmaps.write_builtin(tmp_path):
        assert path.read_bytes() == (envmaps.builtin_dir() / path.name).read_bytes(), path.name


def test_effect_parameters_are_recorded_per_view(recipe, tmp_path, mi):
    from dsgen.pipeline.run import render_dataset

    cfg = tiny(recipe, "dof", views=2, params={"coc": "3:5"})
    render_dataset(cfg, tmp_path / "d", show_progress=False)
    metas = [json.loads(m["json"]) for _, m in read_samples(tmp_path / "d/train/fx-000000.tar")]
    cocs = [m["effect_view"]["coc_px_at_infinity"] for m in metas]
    assert all(3 <= c <= 5 for c in cocs) and cocs[0] != cocs[1]
    assert all(m["effect_params"]["coc"] == [3.0, 5.0] for m in metas)
