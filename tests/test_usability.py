"""The command line as users of other tools expect it: choices listed and completed, usage errors
in one line, settings from a TOML file with flags winning, many images shaded in one process,
and json paths that survive moving a data set and its run together."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tarfile

import pytest
import typer

from dsgen.cli import app
from dsgen.storage import manifest
from tests.helpers import ball, ground, tiny, write_recipe
from tests.test_safety import cli, one_line_error, snapshot

DSGEN = [sys.executable, "-m", "dsgen"]


@pytest.fixture(scope="module")
def data(tmp_path_factory, mi):
    from dsgen.pipeline.run import render_dataset

    d = tmp_path_factory.mktemp("use")
    meshes = {"floor.obj": ground(), "ball.ply": ball(0.5, [0.0, 0.5, 0.0])}
    scenes = [write_recipe(d, "utrain", "train", meshes), write_recipe(d, "utest", "test", meshes)]
    cfg = tiny(scenes, "ao", views=4, test_views=2, val_fraction=0.25, shard_size=2)
    render_dataset(cfg, d / "ds" / "ao", show_progress=False)
    return d / "ds" / "ao"


def _param(command: str, name: str):
    group = typer.main.get_command(app)
    cmd = group.commands[command]
    return cmd, next(p for p in cmd.params if p.name == name)


@pytest.mark.heavy
@pytest.mark.parametrize(
    "command, name, choices",
    [
        ("train", "loss", {"dssim", "l1", "l2", "dssim+l1", "dssim+l2"}),
        ("train", "optimiser", {"adam", "adadelta", "sgd"}),
        ("render", "effect", {"ao", "gi", "dof", "mb", "sss", "aa", "multi", "ibl", "do", "rs"}),
        ("render", "sampler", {"sobol", "independent"}),
        ("evaluate", "split", {"train", "val", "test"}),
        ("evaluate", "device", {"auto", "cpu", "cuda"}),
    ],
)
def test_choice_options_list_and_complete_their_choices(command, name, choices):
    cmd, param = _param(command, name)
    ctx = cmd.make_context(command, [], resilient_parsing=True)
    assert {c.value for c in param.shell_complete(ctx, "")} == choices
    first = sorted(choices)[0]
    assert {c.value for c in param.shell_complete(ctx, first[:1])} >= {first}
    shown = subprocess.run([*DSGEN, command, "-h"], capture_output=True, text=True).stdout
    assert all(c in shown for c in choices)


def test_every_device_option_defaults_to_auto():
    group = typer.main.get_command(app)
    defaults = {
        name: next(p.default for p in cmd.params if p.name == "device")
        for name, cmd in group.commands.items()
        if any(p.name == "device" for p in getattr(cmd, "params", []))
    }
    assert defaults and set(defaults.values()) == {"auto"}, defaults


@pytest.mark.heavy
@pytest.mark.parametrize(
    "args, words",
    [
        (["train", "D", "--out", "R", "--steps", "ten"], ["--steps 'ten'", "integer"]),
        (["train", "D", "--out", "R", "--loss", "l3"], ["--loss 'l3'", "'dssim'"]),
        (["render", "--effect", "fog", "--out", "X"], ["--effect 'fog'", "'ao'"]),
        (["train", "D", "--outt", "R"], ["No such option: --outt"]),
        (["evaluate", "R"], ["Missing argument"]),
        (["evaluate", "R", "D", "--threads", "-1"], ["--threads '-1'", "or equal to 0"]),
    ],
)
def test_usage_errors_are_one_line_exit_2(tmp_path, args, words):
    r = subprocess.run([*DSGEN, *args], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == ""
    (line,) = r.stderr.splitlines()
    assert line.startswith("dsgen: error: ") and all(w in line for w in words), line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.heavy
def test_a_toml_config_sets_train_and_render_and_flags_win(data, tmp_path):
    (tmp_path / "t.toml").write_text('steps = 3\nbatch-size = 2\nloss = "l1"\ncrop = 0\n')
    r = cli("train", data, "--out", tmp_path / "r", "--config", tmp_path / "t.toml",
            "--steps", "2", "--threads", "1")  # fmt: skip
    assert r.exit_code == 0, r.output
    saved = json.loads((tmp_path / "r/config.json").read_text())
    assert (saved["steps"], saved["batch_size"], saved["loss"], saved["crop"]) == (2, 2, "l1", 0)
    scenes = ",".join(manifest.read(data).config["scenes"])
    (tmp_path / "v.toml").write_text("views = 2\ntest-views = 1\nres = 16\nspp = 4\n")
    r = cli("render", "--effect", "ao", "--scenes", scenes, "--config", tmp_path / "v.toml",
            "--spp", "2", "--val-fraction", "0", "--out", tmp_path / "d")  # fmt: skip
    assert r.exit_code == 0, r.output
    config = manifest.read(tmp_path / "d").config
    assert (config["views"], config["test_views"], config["res"], config["spp"]) == (2, 1, 16, 2)


@pytest.mark.parametrize(
    "text, words",
    [
        ('steps = "ten"\n', ["steps = 'ten'", "expected int"]),
        ('loss = "l3"\n', ["loss = 'l3'", "one of 'dssim'"]),
        ("stepz = 3\n", ["unknown setting 'stepz'", "known: steps"]),
        ("steps = \n", ["is not valid TOML"]),
        ("lr = true\n", ["lr = True", "expected float or NoneType"]),
        (None, ["--config", "No such file or directory"]),
    ],
)
def test_a_bad_toml_config_is_one_line_and_writes_nothing(data, tmp_path, text, words):
    if text is not None:  # None: the file is missing
        (tmp_path / "c.toml").write_text(text)
    r = cli("train", data, "--out", tmp_path / "r", "--config", tmp_path / "c.toml")
    one_line_error(r, words[0])
    assert all(w in r.output for w in words) and not (tmp_path / "r").exists()


@pytest.mark.heavy
def test_shade_takes_many_images_in_one_process(data, tmp_path):
    run = tmp_path / "run"
    assert cli("train", data, "--out", run, "--steps", "2", "--crop", "0").exit_code == 0
    inputs = []
    for shard in sorted((data / "test").glob("*.tar")):
        with tarfile.open(shard) as tar:
            for m in tar.getmembers():
                if m.name.endswith(".attrs.exr"):
                    (tmp_path / m.name).write_bytes(tar.extractfile(m).read())
                    inputs.append(tmp_path / m.name)
    assert len(inputs) == 2
    one = tmp_path / "one.exr"
    assert cli("shade", run, inputs[0], "--out", one).exit_code == 0
    r = cli("shade", run, *inputs, "--out", tmp_path / "many")
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in (tmp_path / "many").iterdir())
    assert names == sorted(p.name.replace(".attrs.exr", ".shaded.exr") for p in inputs)
    key = inputs[0].name.replace(".attrs.exr", "")
    assert (tmp_path / "many" / f"{key}.shaded.exr").read_bytes() == one.read_bytes()
    (tmp_path / "twin").mkdir()
    shutil.copy(inputs[0], tmp_path / "twin" / inputs[0].name)
    twins = cli(
        "shade", run, inputs[0], tmp_path / "twin" / inputs[0].name, "--out", tmp_path / "t"
    )
    one_line_error(twins, f"two inputs would both write '{key}.shaded.exr'")
    assert not (tmp_path / "t").exists()
    (tmp_path / "many" / "notes.txt").write_text("mine")
    before = snapshot(tmp_path / "many")
    one_line_error(cli("shade", run, *inputs, "--out", tmp_path / "many"), "notes.txt")
    assert snapshot(tmp_path / "many") == before


def test_missing_built_in_data_is_one_clear_error(monkeypatch, tmp_path):
    """Neither in the installed package nor in a checkout: the error names both places."""
    from dsgen import builtin

    monkeypatch.setattr(builtin, "CHECKOUT", tmp_path)
    with pytest.raises(
        ValueError, match="built-in nope/ is missing .* reinstall dsgen-deep-shading"
    ):
        builtin.folder("_nope", "nope")


@pytest.mark.heavy
def test_a_data_set_and_its_run_moved_together_keep_working(data, tmp_path):
    """Paths in config.json and augment's json are relative to their folders: after a move,
    evaluate finds the data, report the run's data set, and augment resumes as the same run."""
    home = tmp_path / "a"
    shutil.copytree(data, home / "ao")
    assert cli("augment", home / "ao", "--out", home / "aug").exit_code == 0
    r = cli("train", home / "aug", "--out", home / "run", "--steps", "2", "--crop", "0")
    assert r.exit_code == 0, r.output
    assert json.loads((home / "run/config.json").read_text())["data"] == "../aug"
    assert manifest.read(home / "aug").augmentation.source == "../ao"
    moved = tmp_path / "b"
    shutil.move(home, moved)
    r = cli("evaluate", moved / "run", moved / "aug")
    assert r.exit_code == 0, r.output
    table = json.loads((moved / "run/eval-test.json").read_text())
    assert table["run"]["data"] == "../aug"
    assert cli("report", moved / "run").exit_code == 0
    r = cli("augment", moved / "ao", "--out", moved / "aug")  # resumed: the same command
    assert r.exit_code == 0, r.output
