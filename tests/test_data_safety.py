"""Issue 28's families, each fed its bad input: an output that would replace an input, a writer
in a folder that is not its own, damage laundered by a resume, labels that would lie. Every
case exits 2 with one line, and every file that existed before is byte-identical after."""

from __future__ import annotations

import hashlib
import json
import shutil
import signal
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from dsgen.storage import manifest
from tests.datasets.test_capture import rendered
from tests.helpers import as_in_a_terminal, ball, ground, write_recipe
from tests.test_safety import TINY, base, cli, one_line_error, recipes, second, snapshot, trained

pytestmark = pytest.mark.heavy  # its fixtures (test_safety's, test_capture's) render and train

__all__ = ["base", "recipes", "rendered", "second", "trained"]  # fixtures shared with others


@pytest.fixture
def folders(base, trained, tmp_path) -> tuple[Path, Path]:
    """Copies of the AO data set and of the run trained on it."""
    shutil.copytree(base, tmp_path / "ds")
    shutil.copytree(trained, tmp_path / "run")
    return tmp_path / "ds", tmp_path / "run"


def attrs_file(ds: Path, folder: Path) -> Path:
    """One sample's attrs.exr, extracted to a file of its own."""
    shard = sorted((ds / "test").glob("*.tar"))[0]
    with tarfile.open(shard) as tar:
        member = next(m for m in tar.getmembers() if m.name.endswith(".attrs.exr"))
        path = folder / Path(member.name).name
        path.write_bytes(tar.extractfile(member).read())
    return path


@pytest.mark.parametrize(
    "case, message",
    [
        ("export over the checkpoint", "would replace 'checkpoint.pt' of"),
        ("export over the run's config", "would replace 'config.json' of"),
        ("stats over the manifest", "would replace 'dataset.json' of"),
        ("stats over a shard", "would replace 'train/"),
        ("shade over its input", "is the input"),
        ("shade over the checkpoint", "would replace 'checkpoint.pt' of"),
        ("augment into itself", "is the input"),
        ("augment into its parent", "holds the input"),
        ("merge into an input", "is the input"),
        ("train into the data set", "is the input"),
        ("baseline into the data set", "is the input"),
        ("preview into the data set", "is the input"),
        ("export-rgbd into the data set", "is the input"),
        ("ingest into its source", "is the input"),
    ],
)
def test_an_output_never_replaces_an_input(case, message, folders, second, tmp_path):
    ds, run = folders
    attrs = attrs_file(ds, tmp_path)
    args = {
        "export over the checkpoint": ("export", run, "--out", run / "checkpoint.pt"),
        "export over the run's config": ("export", run, "--out", run / "config.json"),
        "stats over the manifest": ("stats", ds, "--out", ds / "dataset.json"),
        "stats over a shard": ("stats", ds, "--out", sorted((ds / "train").glob("*.tar"))[0]),
        "shade over its input": ("shade", run, attrs, "--out", attrs),
        "shade over the checkpoint": ("shade", run, attrs, "--out", run / "checkpoint.pt"),
        "augment into itself": ("augment", ds, "--out", ds),
        "augment into its parent": ("augment", ds, "--out", tmp_path),
        "merge into an input": ("merge", ds, second, "--out", ds),
        "train into the data set": ("train", ds, "--out", ds, "--steps", "1"),
        "baseline into the data set": ("baseline", ds, "--method", "gtao", "--out", ds),
        "preview into the data set": ("preview", ds, "--out", ds),
        "export-rgbd into the data set": ("export-rgbd", ds, "--out", ds),
        "ingest into its source": ("ingest", "rgbd", tmp_path, "--out", tmp_path),
    }[case]
    before = snapshot(tmp_path)
    one_line_error(cli(*args), message)
    assert snapshot(tmp_path) == before


def test_a_link_to_an_input_is_seen_through(folders, tmp_path):
    """The guard compares resolved paths: a link to the checkpoint is the checkpoint."""
    _, run = folders
    (tmp_path / "model.onnx").symlink_to(run / "checkpoint.pt")
    before = snapshot(run)
    one_line_error(cli("export", run, "--out", tmp_path / "model.onnx"), "would replace")
    assert snapshot(run) == before


def test_render_writes_only_into_a_render_of_its_own(folders, second, recipes, tmp_path):
    """A merged set, a folder of other files, and a render augmented in place (its manifest
    lists shards no task makes) are refused before anything is written."""
    ds, _ = folders
    merged = tmp_path / "merged"
    assert cli("merge", ds, second, "--out", merged).exit_code == 0
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    render = ("render", "--effect", "ao", "--scenes", recipes, *TINY)
    for folder, message in ((merged, "but no render.json"), (other, "holds notes.txt")):
        before = snapshot(folder)
        one_line_error(cli(*render, "--out", folder), message)
        assert snapshot(folder) == before
    assert cli("augment", ds).exit_code == 0
    before = snapshot(ds)
    one_line_error(cli(*render, "--out", ds), "shards this render does not make")
    assert snapshot(ds) == before


def test_a_resume_reports_a_damaged_shard_and_never_rehashes_it(folders, recipes):
    """One flipped bit in a complete shard: the rerun of its render exits 2 naming the shard,
    dataset.json keeps the hash it recorded, and verify still finds the damage."""
    ds, _ = folders
    shard = sorted((ds / "train").glob("*.tar"))[0]
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0x10
    shard.write_bytes(bytes(data))
    before = snapshot(ds)
    result = cli("render", "--effect", "ao", "--scenes", recipes, *TINY, "--out", ds)
    one_line_error(result, "differs from the sha256 dataset.json recorded")
    assert shard.name in result.output
    assert snapshot(ds) == before
    assert cli("verify", ds).exit_code != 0


def test_merge_refuses_inputs_that_differ_in_parameters_or_spp(recipes, tmp_path, mi):
    """AO of radius 1 and 3, or of 2 and 4 spp, cannot be one data set: a merge would label
    every sample with the first's values."""
    d = tmp_path / "r"
    d.mkdir()
    other = write_recipe(
        d, "sy", "train", {"floor.obj": ground(), "ball.ply": ball(0.3, [0, 0.3, 0])}
    )
    render = ("render", "--effect", "ao", *TINY)
    assert cli(*render, "--scenes", recipes, "--out", tmp_path / "a").exit_code == 0
    for name, extra, message in (
        ("radius", ("--ao-radius", "3"), "its effect parameters"),
        ("spp", ("--spp", "4"), "its spp"),
        ("sampler", ("--sampler", "independent"), "its sampler"),
    ):
        b = tmp_path / name
        assert cli(*render, *extra, "--scenes", other, "--out", b).exit_code == 0
        one_line_error(cli("merge", tmp_path / "a", b, "--out", tmp_path / f"m-{name}"), message)
        assert not (tmp_path / f"m-{name}").exists()


def test_verify_finds_labels_that_lie(folders):
    """An AO set relabelled gi: its layout does not fit gi, and every sample's json says ao."""
    ds, _ = folders
    meta = json.loads((ds / "dataset.json").read_text())
    meta["effect"] = "gi"
    (ds / "dataset.json").write_text(json.dumps(meta))
    result = cli("verify", ds)
    assert result.exit_code != 0
    assert "effect 'gi' reads Ns, Ps, Ldiff" in result.output
    assert "its json says effect 'ao', dataset.json 'gi'" in result.output


def test_scene_names_are_unique_within_a_render(tmp_path, mi):
    """A user recipe named like a built-in scene does not silently replace it."""
    recipe = write_recipe(tmp_path, "courtyard", "train", {"floor.obj": ground()})
    result = cli(
        "render", "--effect", "ao", "--scenes", f"courtyard,{recipe}", *TINY,
        "--out", tmp_path / "o",
    )  # fmt: skip
    one_line_error(result, "scene name 'courtyard' of")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_at_any_instant_of_start_up_stops_cleanly(base, second, tmp_path, sig):
    """`dsgen merge` sent the signal from 0.15 s to 1.5 s after its start (inside the CLI's
    imports, trimesh's among them, whose `except BaseException` swallowed the stop: the merge
    ran on and exited 0): each run ends with the signal's exit code and at most one line beside
    its progress lines, and a rerun gives the bytes of an uninterrupted merge. (Python's own
    start-up, before dsgen's first line runs, takes about 0.03 s here: a SIGINT then is
    Python's KeyboardInterrupt.)"""
    whole = tmp_path / "whole"
    assert cli("merge", base, second, "--out", whole).exit_code == 0
    command = [sys.executable, "-m", "dsgen", "merge", str(base), str(second), "--out"]
    code = {signal.SIGTERM: 143, signal.SIGINT: 130}[sig]
    for delay in (0.15, 0.3, 0.8, 1.5):
        out = tmp_path / f"m{delay}"
        p = subprocess.Popen(
            [*command, str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            preexec_fn=as_in_a_terminal,
        )
        time.sleep(delay)
        p.send_signal(sig)
        stdout, stderr = p.communicate(timeout=120)
        if p.returncode == 0:  # finished first: complete
            assert b"merged" in stdout
        else:
            assert p.returncode in (code, -sig), (delay, p.returncode, stderr)
            said = stderr.decode().strip().splitlines()
            others = [ln for ln in said if not ln.startswith("merge: ")]  # beside progress
            assert len(others) <= 1 and (not others or said[-1] == others[0]), stderr
            assert cli("merge", base, second, "--out", out).exit_code == 0
        assert snapshot(out) == snapshot(whole) | {"merge.json": (out / "merge.json").read_bytes()}


def nan_checkpoint(run: Path) -> None:
    """One weight of the run's networks (last and best) set to NaN, as a diverged run would
    have it."""
    for path in (run / "checkpoint.pt", run / "best.pt"):
        state = torch.load(path, weights_only=True)
        name = next(k for k, v in state["model"].items() if v.is_floating_point())
        state["model"][name].view(-1)[0] = float("nan")
        torch.save(state, path)


@pytest.mark.parametrize("command", ["evaluate", "export", "shade", "train --resume"])
def test_a_checkpoint_of_non_finite_weights_is_refused_on_load(folders, tmp_path, command):
    """Evaluated, exported, shaded or resumed, a NaN network is refused with one line naming
    the checkpoint, and nothing is written (evaluate wrote NaN into a json that was not
    JSON)."""
    ds, run = folders
    nan_checkpoint(run)
    args = {
        "evaluate": ("evaluate", run, ds),
        "export": ("export", run, "--out", tmp_path / "m.onnx"),
        "shade": ("shade", run, attrs_file(ds, tmp_path), "--out", tmp_path / "o.exr"),
        "train --resume": ("train", ds, "--out", run, "--steps", "4", "--resume"),
    }[command]
    before = snapshot(tmp_path)
    one_line_error(cli(*args), "non-finite weights (NaN or Inf)")
    assert snapshot(tmp_path) == before


def test_shade_masks_and_counts_non_finite_input_pixels(folders, tmp_path):
    """25 NaN pixels in the attributes (a 5 x 5 block of Ns): the output is finite, 0 on those
    pixels, and the count is said on stderr (it was NaN everywhere)."""
    from dsgen.schema import ATTRIBUTES, REFERENCES
    from dsgen.storage import exr

    ds, run = folders
    attrs = attrs_file(ds, tmp_path)
    buffers = [ATTRIBUTES[n] for n in manifest.read(ds).attributes]
    arrays = exr.decode(buffers, attrs.read_bytes())
    arrays["Ns"][4:9, 4:9] = np.nan
    dirty = tmp_path / "dirty.attrs.exr"
    dirty.write_bytes(exr.encode(buffers, arrays))
    result = cli("shade", run, dirty, "--out", tmp_path / "out.exr")
    assert result.exit_code == 0, result.output
    assert "25 pixels of" in result.output and "NaN or Inf inputs" in result.output
    image = exr.decode([REFERENCES["AO"]], (tmp_path / "out.exr").read_bytes())["AO"]
    assert np.isfinite(image).all()
    assert (image[4:9, 4:9] == 0).all()


def test_every_json_dsgen_writes_is_strict_json():
    """Non-finite numbers become null, nested anywhere; a strict parser reads the text."""
    from dsgen.storage import jsondata

    text = jsondata.dumps({"ssim": float("nan"), "rows": [1.0, float("inf"), {"x": -float("inf")}]})

    def refuse(name):
        raise ValueError(name)

    assert json.loads(text, parse_constant=refuse) == {
        "ssim": None,
        "rows": [1.0, None, {"x": None}],
    }


@pytest.fixture
def capture(rendered, tmp_path) -> Path:
    """A copy of test_capture's exported capture (courtyard, three 48 x 48 frames)."""
    shutil.copytree(rendered / "cap", tmp_path / "cap")
    return tmp_path / "cap"


def spoil(capture: Path, case: str) -> None:
    seq = capture / "courtyard"
    first = sorted((seq / "depth").glob("*.png"))[0]
    calib = json.loads((seq / "intrinsics.json").read_text())
    if case == "8-bit depth":
        units = np.asarray(Image.open(first), np.float64)
        Image.fromarray(np.clip(units / 256, 0, 255).astype(np.uint8)).save(first)
    elif case == "all-zero depth":
        for path in (seq / "depth").glob("*.png"):
            Image.fromarray(np.zeros((48, 48), np.uint16)).save(path)
    elif case == "intrinsics not json":
        (seq / "intrinsics.json").write_text("{fx: 50")
    elif case == "fx a word":
        (seq / "intrinsics.json").write_text(json.dumps({**calib, "fx": "fifty"}))
    elif case in ("fx nan", "fx negative", "depth_scale 0", "no fy"):
        key, value = {"fx nan": ("fx", "nan"), "fx negative": ("fx", -50.0),
                      "depth_scale 0": ("depth_scale", 0), "no fy": ("fy", None)}[case]  # fmt: skip
        if value is None:
            del calib[key]
        else:
            calib[key] = float(value)
        (seq / "intrinsics.json").write_text(json.dumps(calib))


@pytest.mark.parametrize(
    "case, extra, message",
    [
        ("8-bit depth", (), "(8 bits a channel); expected 16-bit PNG depth"),
        ("all-zero depth", (), "has no pixel between --min-depth"),
        ("fx nan", (), "fx, fy, cx, cy must be finite"),
        ("fx negative", (), "focal lengths must be > 0 pixels, got fx -50.0"),
        ("depth_scale 0", (), "depth_scale must be finite and > 0"),
        ("no fy", (), "lacks fy; expected fx, fy, cx, cy"),
        ("intrinsics not json", (), "intrinsics.json' is not valid JSON"),
        ("fx a word", (), "fx 'fifty' is not a number"),
        ("edge -1", ("--edge", "-1"), "--edge must be a share of the depth > 0, got -1.0"),
        ("max-depth inf", ("--max-depth", "inf"), "0 < min < max"),
        ("doffs nan", ("--doffs", "nan"), "--doffs must be finite, got nan"),
        ("depth-scale inf", ("--depth-scale", "inf"), "--depth-scale must be finite and > 0"),
        ("intrinsics nan", ("--intrinsics", "nan,50,23.5,23.5"), "must be finite, got nan"),
    ],
)
def test_ingest_refuses_nonsense_before_writing(capture, tmp_path, case, extra, message):
    spoil(capture, case)
    out = tmp_path / "rs"
    one_line_error(
        cli("ingest", "rgbd", capture, "--out", out, "--max-depth", "60", *extra), message
    )
    assert not out.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (("--exposure", "nan"), "--exposure must be finite and > 0, got nan"),
        (("--exposure", "-1"), "--exposure must be finite and > 0, got -1.0"),
        (("--depth-scale", "0"), "--depth-scale must be finite and > 0, got 0.0"),
    ],
)
def test_export_rgbd_refuses_nonsense_before_writing(rendered, tmp_path, args, message):
    out = tmp_path / "cap"
    one_line_error(cli("export-rgbd", rendered / "ds", "--out", out, *args), message)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_a_baseline_setting_has_an_upper_bound(folders, tmp_path):
    """steps=100000000 ran silently for minutes on 32 x 32 images."""
    ds, _ = folders
    result = cli("baseline", ds, "--method", "gtao", "--param", "steps=100000000")
    one_line_error(result, "setting steps=100000000: expected at most 1024")


def test_a_closed_pipe_ends_quietly_as_sigpipe_would():
    """`dsgen baselines | head -1`: the reader closes the pipe; no BrokenPipeError, exit 141."""
    p = subprocess.Popen(
        [sys.executable, "-m", "dsgen", "baselines"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    p.stdout.close()  # before the command writes its first line
    _, stderr = p.communicate(timeout=60)
    assert p.returncode == 141 and stderr == b"", stderr


def test_a_write_error_names_the_file_asked_for_not_the_temporary(folders):
    """A folder nobody may create files in (/proc, even as root): the one line names --out's
    path, not the temporary dsgen writes first (which it named before)."""
    ds, _ = folders
    result = cli("stats", ds, "--out", "/proc/stats.json")
    one_line_error(result, "'/proc/stats.json':", progress=True)
    assert ".tmp" not in result.output


def test_a_failed_ingest_that_wrote_nothing_does_not_block_the_corrected_one(capture, tmp_path):
    """A colour frame cut after its header fails mid-ingest: no shard was whole, so no
    ingest.json stays behind, and the corrected command with other options runs."""
    first = sorted((capture / "courtyard" / "rgb").glob("*.png"))[0]
    whole = first.read_bytes()
    first.write_bytes(whole[:120])
    out = tmp_path / "rs"
    result = cli("ingest", "rgbd", capture, "--out", out, "--max-depth", "60")
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) <= 2, result.output
    assert not (out / "ingest.json").exists()
    first.write_bytes(whole)
    fixed = cli("ingest", "rgbd", capture, "--out", out, "--max-depth", "60", "--edge", "0.1")
    assert fixed.exit_code == 0, fixed.output


def test_render_into_an_ingested_capture_is_refused_before_writing(rendered, tmp_path):
    """It wrote shards, render.json and timing/ into the capture before failing, then told the
    user to delete a healthy captured shard."""
    rs = tmp_path / "rs"
    shutil.copytree(rendered / "rs", rs)
    before = snapshot(rs)
    result = cli("render", "--effect", "ao", "--scenes", "courtyard", *TINY, "--out", rs)
    one_line_error(result, "but no render.json")
    assert snapshot(rs) == before


def test_a_damaged_exr_is_one_line_without_the_librarys_text(folders):
    """Bytes inside an attrs.exr spoiled and the checksum updated (damage it cannot see):
    stats stops with `damaged EXR (...)` naming the sample, and no library warning."""
    ds, _ = folders
    shard = sorted((ds / "train").glob("*.tar"))[0]
    with tarfile.open(shard) as tar:
        info = next(i for i in tar.getmembers() if i.name.endswith("attrs.exr"))
    data = bytearray(shard.read_bytes())
    middle = info.offset_data + info.size // 2
    data[middle : middle + 64] = b"\xff" * 64
    shard.write_bytes(bytes(data))
    meta = json.loads((ds / "dataset.json").read_text())
    meta["shards"][0]["sha256"] = hashlib.sha256(bytes(data)).hexdigest()
    (ds / "dataset.json").write_text(json.dumps(meta))
    result = cli("stats", ds)
    one_line_error(result, "damaged EXR (", progress=True)
    assert "Warning" not in result.output and "EXR_ERR" in result.output


def test_preview_and_baseline_write_only_into_their_own_folders(folders, tmp_path):
    """A folder holding a user's file is refused (preview wrote train.png over anyone's); a
    folder of their own earlier output is written over, as a rerun expects."""
    ds, _ = folders
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "train.png").write_bytes(b"a user's picture")
    (mine / "notes.txt").write_text("mine")
    before = snapshot(mine)
    one_line_error(cli("preview", ds, "--out", mine), "holds notes.txt, which preview does not")
    one_line_error(cli("baseline", ds, "--method", "gtao", "--out", mine), "which baseline does")
    assert snapshot(mine) == before
    for args in (("preview", ds, "--out", tmp_path / "pv"),
                 ("baseline", ds, "--method", "gtao", "--out", tmp_path / "bl")):  # fmt: skip
        assert cli(*args).exit_code == 0 and cli(*args).exit_code == 0  # a rerun over itself


def test_estimate_noise_refuses_replicates_that_do_not_split_the_spp(mi):
    """The renderer's own check, for callers that skip RenderConfig's: one line naming spp."""
    from dsgen.camera import Camera, look_at
    from dsgen.render.estimate import estimate_noise
    from dsgen.render.integrators.ao import ao_radiance

    scene = mi.load_dict({"type": "scene"})
    camera = Camera(look_at([0, 2, 3], [0, 0, 0]), 50.0, 8, 8)
    radiance = ao_radiance(scene, 1.0, True)
    with pytest.raises(ValueError, match="spp a multiple of 4, got 6"):
        estimate_noise(camera, scene, radiance, 6, 0, 4)
    image, stderr = estimate_noise(camera, scene, radiance, 8, 0, 4)
    assert (image == 1).all() and (stderr == 0).all()  # nothing occludes an empty scene
