"""The command line end to end on tiny renders: outputs, determinism, resume, every bad input."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from rich.markup import escape
from typer.testing import CliRunner

from dsgen import augment, sample
from dsgen.cli import app
from dsgen.storage.shards import read_samples

TINY = ["--res", "16", "--spp", "4", "--test-spp", "8", "--shard-size", "2"]


@pytest.fixture(scope="module")
def recipes(tmp_path_factory) -> dict[str, Path]:
    """Small user recipes: a train and a test scene from mesh files, and broken ones."""
    d = tmp_path_factory.mktemp("recipes")
    floor = trimesh.creation.box((6, 0.2, 6))
    floor.apply_translation([0, -0.1, 0])
    floor.export(d / "floor.obj")
    ball = trimesh.creation.icosphere(2, 0.6)
    ball.apply_translation([0.5, 0.6, 0])
    ball.export(d / "ball.ply")
    crate = trimesh.creation.box((1, 1, 1))
    crate.apply_translation([-1, 0.5, 0.5])
    crate.export(d / "crate.stl")
    (d / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    (d / "nan.obj").write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    (d / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")

    def recipe(name, split, meshes):
        lines = [f'name = "{name}"', f'split = "{split}"']
        for m in meshes:
            lines += ["[[mesh]]", f'path = "{m}"']
        path = d / f"{name}.toml"
        path.write_text("\n".join(lines) + "\n")
        return path

    return {
        "train": recipe("yard", "train", ["floor.obj", "ball.ply"]),
        "test": recipe("depot", "test", ["floor.obj", "crate.stl"]),
        "empty": recipe("empty", "train", ["points.obj"]),
        "nan": recipe("nanscene", "train", ["floor.obj", "nan.obj"]),
        "missing": recipe("missing", "train", ["nothere.obj"]),
        "broken": recipe("broken", "train", ["broken.ply"]),
    }


def run(*args: str):
    return CliRunner().invoke(app, list(args))


def render_args(out: Path, recipes, *extra: str) -> list[str]:
    """`dsgen render` arguments for the two tiny recipe scenes."""
    scenes = f"{recipes['train']},{recipes['test']}"
    base = ["render", "--effect", "ao", "--views", "5", "--test-views", "2", "--scenes", scenes]
    return [*base, "--out", str(out), *TINY, *extra]


def render(out: Path, recipes, *extra: str):
    return run(*render_args(out, recipes, *extra))


def members_by_key(out: Path) -> dict[str, dict[str, bytes]]:
    return {k: m for p in sorted(out.rglob("*.tar")) for k, m in read_samples(p)}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, recipes, mi) -> Path:
    out = tmp_path_factory.mktemp("ds") / "ao"
    result = render(out, recipes, "--attributes", "all")
    assert result.exit_code == 0, result.output
    return out


def test_render_writes_the_layout(dataset):
    meta = json.loads((dataset / "dataset.json").read_text())
    assert meta["complete"] and meta["effect"] == "ao"
    # 5 views per train scene, val fraction 0.1 -> round(0.5) = 0 val; 2 test views.
    assert meta["samples"] == {"train": 5, "val": 0, "test": 2}
    assert sorted(p.relative_to(dataset).as_posix() for p in dataset.rglob("*.tar")) == [
        "test/depot-000000.tar",
        "train/yard-000000.tar",
        "train/yard-000002.tar",
        "train/yard-000004.tar",
    ]
    for shard in meta["shards"]:
        assert hashlib.sha256((dataset / shard["path"]).read_bytes()).hexdigest() == shard["sha256"]
    assert meta["versions"]["variant"] in ("llvm_ad_rgb", "cuda_ad_rgb")
    assert meta["attributes"]["Ps"] == ["Ps.X", "Ps.Y", "Ps.Z"]


def test_sample_json_holds_provenance_and_intrinsics(dataset):
    for key, m in members_by_key(dataset).items():
        attrs, ref, info = sample.decode(m)
        assert info["scene"] in ("yard", "depot") and key == f"{info['scene']}-{info['view']:06d}"
        assert info["spp"] == (8 if info["split"] == "test" else 4)
        assert info["effect_params"] == {"radius": 1.0, "weighting": "cosine"}
        assert "timing" not in info  # shard bytes do not depend on the machine's speed
        cam = info["camera"]
        K, to_world = np.array(cam["K"]), np.array(cam["to_world"])
        assert cam["width"] == cam["height"] == 16 and cam["fov_deg"] == 50.0
        m_ = attrs["mask"][..., 0] > 0
        rows, cols = np.nonzero(m_)
        Ps = attrs["Ps"][m_].astype(np.float64)
        uv = (Ps @ K.T)[:, :2] / Ps[:, 2:3]
        # Half floats hold Ps to about 1e-3 relative: the projection stays within its pixel.
        assert np.all(np.abs(uv - np.stack([cols + 0.5, rows + 0.5], 1)) < 0.05)
        assert np.allclose(to_world[3], [0, 0, 0, 1])
        assert ref.shape == (16, 16, 1) and 0 <= ref.min() and ref.max() <= 1


@pytest.mark.heavy
def test_same_seed_same_bytes_in_another_process(dataset, recipes, tmp_path):
    """A second render in a fresh process with one thread gives identical shard bytes; the
    render seconds are beside them, in timing/<split>/<shard>.json."""
    out = tmp_path / "again"
    cmd = [sys.executable, "-m", "dsgen"]
    cmd += render_args(out, recipes, "--attributes", "all", "--threads", "1")
    subprocess.run(cmd, check=True, capture_output=True, env={**os.environ, "COLUMNS": "80"})
    shards = sorted(p.relative_to(dataset) for p in dataset.rglob("*.tar"))
    assert shards == sorted(p.relative_to(out) for p in out.rglob("*.tar"))
    for rel in shards:
        assert (dataset / rel).read_bytes() == (out / rel).read_bytes(), rel
    for rel in shards:
        timing = json.loads((out / "timing" / rel.with_suffix(".json")).read_text())
        assert list(timing) == [k for k, _ in read_samples(out / rel)]
        for t in timing.values():
            assert set(t) == {"view_s", "attributes_s", "reference_s"} and t["view_s"] >= 0


def test_different_views_have_different_cameras(dataset):
    cams = [json.loads(m["json"])["camera"]["to_world"] for m in members_by_key(dataset).values()]
    assert len({json.dumps(c) for c in cams}) == len(cams)


def test_resume_renders_only_missing_shards(recipes, tmp_path):
    out = tmp_path / "resume"
    assert render(out, recipes).exit_code == 0
    victim = out / "train" / "yard-000002.tar"
    keep = out / "train" / "yard-000000.tar"
    before, stamp = dict(read_samples(victim)), keep.stat().st_mtime_ns
    victim.unlink()
    victim.with_name(victim.name + ".tmp").write_bytes(b"half-written by a killed run")
    result = render(out, recipes)
    assert result.exit_code == 0, result.output
    assert keep.stat().st_mtime_ns == stamp  # complete shards are not touched
    after = dict(read_samples(victim))
    assert after.keys() == before.keys() == {"yard-000002", "yard-000003"}
    for key in after:
        assert after[key]["attrs.exr"] == before[key]["attrs.exr"]
        assert after[key]["ref.exr"] == before[key]["ref.exr"]
    assert not list(out.rglob("*.tmp"))
    assert json.loads((out / "dataset.json").read_text())["complete"]


@pytest.mark.heavy
def test_val_references_at_their_own_spp_and_old_renders_resume(recipes, tmp_path):
    """--val-spp renders val at its own spp (one view of 10 per train scene: val fraction 0.1);
    a render.json from before the option resumes as if val had the train spp."""
    out = tmp_path / "valspp"
    args = render_args(out, recipes, "--views", "10", "--val-spp", "8")
    assert run(*args).exit_code == 0
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["spp"] == {"train": 4, "val": 8, "test": 8}
    spp = {
        info["split"]: info["spp"]
        for m in members_by_key(out).values()
        for info in [json.loads(m["json"])]
    }
    assert spp == {"train": 4, "val": 8, "test": 8}
    old = tmp_path / "old"
    assert render(old, recipes).exit_code == 0
    cfg = json.loads((old / "render.json").read_text())
    del cfg["val_spp"]
    (old / "render.json").write_text(json.dumps(cfg))
    result = render(old, recipes)
    assert result.exit_code == 0, result.output
    assert "--val-spp" not in result.output


@pytest.mark.parametrize(
    "args, message",
    [
        (["--effect", "sss"], "--noise: effect 'sss' has a deterministic reference"),
        (["--effect", "mb"], "--noise: effect 'mb' has a deterministic reference"),
        (["--spp", "6"], "--noise: spp 6 does not split into 4 replicates"),
        (["--test-spp", "10"], "--noise: spp 10 does not split into 4 replicates"),
        (["--effect", "aa", "--param", "factor=3"], "--noise: spp 9 does not split"),
    ],
)
def test_noise_an_effect_or_spp_cannot_support_fails_with_one_line(
    recipes, tmp_path, args, message
):
    """Before anything is written: no folder made, one line, exit 2."""
    result = render(tmp_path / "o", recipes, "--noise", *args)
    assert result.exit_code == 2, result.output
    assert message in result.output and "expected" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_noise_is_stored_recorded_and_survives_augment(recipes, tmp_path, mi):
    """`--noise`: every ref.exr holds the stderr layer (non-negative, 0 where every sample
    agrees: the sky), each json its sampler, replicates and noise summary, dataset.json the
    sampler and each split's relative noise, which `dsgen stats` prints; augment rotates the
    layer with the reference and verify passes both."""
    from dsgen.sample import decode, decode_stderr

    out = tmp_path / "noisy"
    result = render(out, recipes, "--noise")
    assert result.exit_code == 0, result.output
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["sampler"] == "sobol" and set(meta["noise"]) == {"train", "test"}
    assert all(0 < v < 1 for v in meta["noise"].values()), meta["noise"]
    for members in members_by_key(out).values():
        _, reference, info = decode(members)
        stderr = decode_stderr(members, info)
        assert info["sampler"] == "sobol" and info["noise_replicates"] == 4
        assert stderr.shape == reference.shape and (stderr >= 0).all()
        assert info["reference_noise"]["pixels"] > 0
    stats = run("stats", str(out))
    assert stats.exit_code == 0, stats.output
    (first,) = [line for line in stats.output.splitlines() if line.startswith("sampler ")]
    assert first.startswith("sampler sobol;") and f"train {meta['noise']['train']:.4f}" in first
    assert "stderr.Y" in stats.output
    assert run("augment", str(out)).exit_code == 0
    samples = members_by_key(out)
    turned = [
        m for m in samples.values() if json.loads(m["json"])["augmentation"]["transform"] == "rot90"
    ]
    assert turned
    for members in turned:
        info = json.loads(members["json"])
        base = samples[info["source"]]
        np.testing.assert_array_equal(
            decode_stderr(members, info),
            augment.image(decode_stderr(base, json.loads(base["json"])), "rot90"),
        )
    assert run("verify", str(out)).exit_code == 0


@pytest.mark.heavy
def test_the_sampler_is_recorded_and_old_renders_resume_with_theirs(recipes, tmp_path):
    """--sampler independent is recorded and gives other bytes than sobol; a render.json from
    before --sampler (white noise) resumes only with --sampler independent, and says so."""
    white, sobol = tmp_path / "white", tmp_path / "sobol"
    assert render(white, recipes, "--sampler", "independent").exit_code == 0
    assert render(sobol, recipes).exit_code == 0
    assert json.loads((white / "dataset.json").read_text())["sampler"] == "independent"
    key, members = next(iter(members_by_key(white).items()))
    assert json.loads(members["json"])["sampler"] == "independent"
    assert members["ref.exr"] != members_by_key(sobol)[key]["ref.exr"]
    cfg = json.loads((white / "render.json").read_text())
    del cfg["sampler"], cfg["noise"]
    (white / "render.json").write_text(json.dumps(cfg))
    result = render(white, recipes)
    assert result.exit_code == 2 and "differs in: sampler" in result.output
    assert render(white, recipes, "--sampler", "independent").exit_code == 0


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize(
    "args, message",
    [
        (["--effect", "dfo"], "--effect 'dfo' is not one of 'ao', 'gi'"),
        (["--scenes", "atlantis"], "unknown scene 'atlantis'; known: train, test, all"),
        (["--views", "0"], "--views must be >= 1, got 0"),
        (["--spp", "0"], "--spp must be >= 1, got 0"),
        (["--test-spp", "-3"], "--test-spp must be >= 1, got -3"),
        (["--val-spp", "0"], "--val-spp must be >= 1, got 0"),
        (["--res", "4"], "--res must be >= 8, got 4"),
        (["--val-fraction", "1.5"], "--val-fraction must be in [0, 1), got 1.5"),
        (["--ao-weighting", "gauss"], "--ao-weighting 'gauss' is not one of 'cosine', 'uniform'"),
        (["--ao-radius", "-1"], "--ao-radius must be > 0, got -1.0"),
        (["--variant", "scalar_spectral"], "unknown variant 'scalar_spectral'"),
        (["--attributes", "Ps,Qs"], "unknown attribute 'Qs'"),
        (["--ao-radius", "inf"], "ao parameter radius: expected a finite number, got inf"),
        (["--param", "radius=nan"], "ao parameter radius: expected a finite number, got nan"),
        (["--seed", "-1"], "--seed must be in [0, 2^32), got -1"),
        (["--gi-radius", "3"], "--gi-radius applies to gi, not 'ao'"),
        (["--envmap", "sky"], "--envmap applies to ibl, do, not 'ao'"),
        (["--effect", "gi", "--ao-radius", "3"], "--ao-radius applies to ao, multi, do, not 'gi'"),
        (["--min-coverage", "1.5"], "--min-coverage must be in [0, 1], got 1.5"),
        (["--threads", "-2"], "--threads must be >= 0 (0: all cores), got -2"),
        (["--workers", "0"], "--workers must be >= 1, got 0"),
        (["--res", "100000"], "--res 100000: one view needs about"),
        (
            ["--sampler", "nope"],
            "--sampler 'nope' is not one of 'sobol', 'independent'",
        ),
        (["--spp", str(2**31 + 1)], f"--spp {2**31 + 1}: expected at most 2^31 samples per pixel"),
    ],
)
def test_bad_values_fail_with_one_line(recipes, tmp_path, args, message):
    base = {
        "--effect": "ao",
        "--views": "3",
        "--scenes": str(recipes["train"]),
        "--out": str(tmp_path / "o"),
    }
    for k, v in zip(args[::2], args[1::2], strict=True):
        base[k] = v
    result = run(
        "render", *[x for kv in base.items() for x in kv], "--res", base.get("--res", "16")
    )
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "dataset.json").exists()


@pytest.mark.parametrize(
    "which, message",
    [
        ("empty", "holds no triangle meshes"),
        ("nan", "has 1 non-finite vertices"),
        ("missing", "cannot read mesh"),
        ("broken", "cannot read mesh"),
    ],
)
def test_bad_meshes_fail_with_one_line(recipes, tmp_path, which, message, mi):
    result = run(
        "render",
        "--effect",
        "ao",
        "--views",
        "2",
        "--scenes",
        str(recipes[which]),
        "--out",
        str(tmp_path / "o"),
        *TINY,
    )
    assert result.exit_code == 2, result.output
    assert message in result.output and len(result.output.strip().splitlines()) == 1


def test_output_path_that_is_a_file(recipes, tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("keep me")
    result = run("render", "--effect", "ao", "--scenes", str(recipes["train"]), "--out", str(f))
    assert result.exit_code == 2 and "is a file" in result.output
    assert f.read_text() == "keep me"


def test_a_different_render_into_existing_data_is_refused(dataset, recipes):
    before = snapshot(dataset)
    result = render(dataset, recipes, "--attributes", "all", "--seed", "5")
    assert result.exit_code == 2 and "holds a different render (differs in: seed)" in result.output
    assert snapshot(dataset) == before


def test_preview_writes_contact_sheets(dataset, tmp_path):
    from PIL import Image

    result = run("preview", str(dataset), "--samples", "3", "--out", str(tmp_path / "pv"))
    assert result.exit_code == 0, result.output
    train = Image.open(tmp_path / "pv" / "train.png")
    # 13 stored buffers (12 attributes + AO) in columns, 3 samples in rows.
    assert train.width == 13 * 160 and train.height == 3 * (160 + 28)
    px = np.asarray(train)
    assert px.std() > 10  # real pictures, not a blank sheet
    assert (tmp_path / "pv" / "test.png").exists()


def test_preview_of_a_folder_without_data_set(tmp_path):
    result = run("preview", str(tmp_path))
    assert result.exit_code == 2 and "is not a dsgen data set" in result.output


def test_preview_needs_one_sample_or_more(dataset, tmp_path):
    result = run("preview", str(dataset), "--samples", "0", "--out", str(tmp_path / "pv"))
    assert result.exit_code == 2 and "--samples must be >= 1 per split, got 0" in result.output
    assert not (tmp_path / "pv").exists()


def test_a_broken_recipe_in_dsgen_scenes_is_one_line(tmp_path, monkeypatch):
    (tmp_path / "bad.toml").write_text('name = "bad"\nsplit = "train"\n[[mesh]\n')
    monkeypatch.setenv("DSGEN_SCENES", str(tmp_path))
    result = run("scenes", "list")
    assert result.exit_code == 2, result.output
    assert "cannot read scene recipe" in result.output and "bad.toml" in result.output
    assert len(result.output.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "module, cls, command, passed",
    [
        ("dsgen.pipeline.config", "RenderConfig", "render", {"scenes", "texture_dirs", "params"}),
        ("dsgen.learn.config", "TrainConfig", "train", {"data", "out"}),
    ],
)
def test_config_options_are_the_dataclass_fields(module, cls, command, passed):
    """Found by import, the fields are the dataclass's (names, defaults, resolved types); every
    field is an option with its docstring as help, or one the command passes itself."""
    import dataclasses
    import importlib

    import typer

    from dsgen.options import FACTORY, config_fields

    config = getattr(importlib.import_module(module), cls)
    real = {f.name: f for f in dataclasses.fields(config)}
    parsed = config_fields(config)
    assert [f.name for f in parsed] == list(real)
    for f in parsed:
        want = real[f.name].default
        if want is dataclasses.MISSING:
            made = real[f.name].default_factory is not dataclasses.MISSING
            want = FACTORY if made else inspect_empty()
        assert f.default is want or f.default == want, f.name
        assert not isinstance(f.type, str), f.name  # resolved, not a string annotation
    cmd = typer.main.get_command(app).commands[command]
    options = {p.name: p for p in cmd.params if p.param_type_name == "option"}
    for f in parsed:
        if f.name in passed:
            continue
        assert options[f.name].help == escape(f.doc)  # shown as written, not as markup
        if f.default is not inspect_empty():
            assert options[f.name].default == f.default, f.name


def test_help_shows_bracketed_words_as_written():
    """Every command's -h shows each option's bracketed words (pip install 'dsgen[ray]'), which
    Rich markup read as a style tag and dropped."""
    import re

    import typer

    group = typer.main.get_command(app)
    checked = 0
    for name, cmd in group.commands.items():
        shown = CliRunner().invoke(app, [name, "-h"], env={"COLUMNS": "200"}).output
        for param in cmd.params:
            for word in re.findall(r"\w+\[[^\]\s]*\]", (param.help or "").replace("\\[", "[")):
                assert word in shown, (name, param.name, word)
                checked += 1
    assert checked  # the render command's --executor has one


def inspect_empty():
    import inspect

    return inspect.Parameter.empty


def test_cli_conventions(monkeypatch):
    """--version from the package metadata, -h everywhere, shell completion, no one-letter long
    options, one --out for every command's output, --workers meaning render processes only."""
    from importlib.metadata import version

    import typer

    runner = CliRunner()
    result = runner.invoke(app, ["--version"])
    want = f"dsgen {version('dsgen-deep-shading')}"
    assert result.exit_code == 0 and result.output.strip() == want
    # The shell is detected from the parent processes (shellingham), which a job without a
    # terminal may not reveal: pin it, so the test checks completion and not the runner.
    monkeypatch.setattr("typer.completion._get_shell_name", lambda: "bash")
    completion = runner.invoke(app, ["--show-completion"])
    assert completion.exit_code == 0 and "complete -o default" in completion.output
    group = typer.main.get_command(app)
    commands = {name: cmd for name, cmd in group.commands.items() if name != "scenes"}
    assert runner.invoke(app, ["-h"]).exit_code == 0
    for name, cmd in commands.items():
        assert runner.invoke(app, [name, "-h"]).exit_code == 0, name
        longs = [o for p in cmd.params for o in getattr(p, "opts", []) if o.startswith("--")]
        assert all(len(o) > 3 for o in longs), (name, longs)
        assert not {"--json", "--onnx"} & set(longs), name
    writers = ("render", "augment", "preview", "stats", "merge", "train", "baseline", "shade",
               "export", "envmaps")  # fmt: skip
    for name in writers:
        assert "--out" in [o for p in commands[name].params for o in getattr(p, "opts", [])], name
    workers = [n for n, c in commands.items() if any("--workers" in p.opts for p in c.params)]
    assert workers == ["render"]
