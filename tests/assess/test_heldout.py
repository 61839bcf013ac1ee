"""Issue 29's discipline: the checkpoint chosen on val (best.pt), evaluation on base views with a
sheet of several scenes, and held-out test sets from other seeds (render --holdout, eval-holdout).
Its threads: tests/ground/test_threads.py; its held-out recipes: tests/pipeline/test_plan.py."""

from __future__ import annotations

import json

import pytest
import torch
from typer.testing import CliRunner

from dsgen.assess.evaluate import round_robin
from dsgen.cli import app
from dsgen.storage import manifest
from tests.helpers import ball, ground, tiny, write_recipe
from tests.test_safety import one_line_error


def cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


# ---------------------------------------------------------------- runs


@pytest.fixture(scope="module")
def recipes(tmp_path_factory):
    d = tmp_path_factory.mktemp("ho")
    meshes = {"floor.obj": ground(), "ball.ply": ball(0.45, [0.0, 0.45, 0.0])}
    train = write_recipe(d, "hotrain", "train", meshes)
    tests = [write_recipe(d, f"hotest{i}", "test", meshes) for i in range(2)]
    return train, tests


@pytest.fixture(scope="module")
def data(recipes, tmp_path_factory, mi):
    from dsgen.pipeline.run import render_dataset

    root = tmp_path_factory.mktemp("hods")
    train, tests = recipes
    cfg = tiny([train, *tests], "ao", views=8, test_views=2, val_fraction=0.5, shard_size=4)
    render_dataset(cfg, root / "ao", show_progress=False)
    return root / "ao"


@pytest.fixture(scope="module")
def run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("horun") / "r"
    r = cli(
        "train", data, "--out", out, "--steps", "12", "--batch-size", "2", "--val-every", "2",
        "--checkpoint-every", "4", "--crop", "0", "--threads", "1", "--lr", "0.03",
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "train: 1 CPU threads (--threads)" in r.output
    return out


def test_a_run_records_its_threads_and_a_resume_keeps_them(run, data, tmp_path):
    assert json.loads((run / "config.json").read_text())["threads"] == 1
    r = cli("train", data, "--out", run, "--steps", "14", "--resume")
    assert r.exit_code == 0, r.output
    assert "train: 1 CPU threads (--threads)" in r.output
    one_line_error(cli("train", data, "--out", tmp_path / "n", "--threads", "-1"), "--threads")
    assert not (tmp_path / "n").exists()


def test_best_pt_is_the_lowest_val_dssim_and_evaluate_says_so(run, data):
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    val = {r["step"]: r["dssim"] for r in rows if r["split"] == "val"}
    best = min(val, key=val.get)
    state = torch.load(run / "best.pt", weights_only=True)
    assert state["step"] == best and state["val"]["dssim"] == pytest.approx(val[best])
    r = cli("evaluate", run, data)
    assert r.exit_code == 0, r.output
    assert f"network: best.pt, step {best} (lowest val DSSIM)" in r.output
    chosen = json.loads((run / "eval-test.json").read_text())["run"]["checkpoint"]
    assert chosen["file"] == "best.pt" and chosen["step"] == best
    r = cli("evaluate", run, data, "--checkpoint", "last")
    last = torch.load(run / "checkpoint.pt", weights_only=True)["step"]
    assert r.exit_code == 0 and f"network: checkpoint.pt, step {last} (last step)" in r.output
    one_line_error(
        cli("evaluate", run, data, "--checkpoint", "first"),
        "--checkpoint 'first' is not one of 'best', 'last'",
    )


def test_evaluate_scores_base_views_unless_asked(run, data, tmp_path):
    aug = tmp_path / "aug"
    assert cli("augment", data, "--out", aug).exit_code == 0
    base = manifest.read(data).samples["test"]
    for views, factor in (("base", 1), ("all", manifest.read(aug).samples["test"] // base)):
        r = cli("baseline", aug, "--method", "trivial", "--views", views, "--threads", "1")
        assert r.exit_code == 0, r.output
        overall = next(ln for ln in r.output.splitlines() if ln.startswith("overall"))
        assert int(overall.split()[1]) == base * factor, r.output
    assert manifest.read(aug).samples["test"] > base
    one_line_error(cli("evaluate", run, aug, "--views", "some"), "--views 'some' is not one of")


def test_the_sheet_takes_one_scene_after_another():
    groups = [["a1", "a2", "a3"], ["b1"], ["c1", "c2"]]
    assert round_robin(groups, 4) == ["a1", "b1", "c1", "a2"]
    assert round_robin(groups, 10) == ["a1", "b1", "c1", "a2", "c2", "a3"]


# ---------------------------------------------------------------- held-out sets


@pytest.mark.heavy
def test_a_holdout_set_has_other_views_and_is_evaluated_apart(recipes, data, run, tmp_path):
    _, tests = recipes
    out = tmp_path / "holdout"
    r = cli(
        "render", "--effect", "ao", "--scenes", ",".join(map(str, tests)), "--holdout",
        "--views", "1", "--test-views", "2", "--res", "16", "--spp", "2",
        "--out", out,
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    meta = manifest.read(out)
    assert meta.config["holdout"] and set(meta.samples) >= {"test"}
    assert meta.samples["test"] == 4 and meta.samples["train"] == 0

    def cameras(ds):
        from dsgen.learn.loader import ShardDataset

        return {k: json.dumps(j["camera"]) for k, _, _, j in ShardDataset(ds, "test").samples()}

    theirs, ours = cameras(data), cameras(out)
    assert set(theirs) == set(ours)  # same scenes and view indices ...
    assert all(theirs[k] != ours[k] for k in ours)  # ... other views
    r = cli("evaluate", run, out, "--baseline", "all")
    assert r.exit_code == 0, r.output
    assert (run / "eval-holdout.json").is_file() and "eval-holdout.json" in r.output
    assert cli("evaluate", run, data, "--baseline", "all").exit_code == 0
    r = cli("report", run)
    assert r.exit_code == 0, r.output
    held = json.loads((run / "eval-holdout.json").read_text())["overall"]
    assert f"{held['ssim']:.3f} / " in r.output and "(4)" in r.output
