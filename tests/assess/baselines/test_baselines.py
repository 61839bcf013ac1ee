"""The baseline table swept (timm-style): every method on rendered test scenes of its effect
beats the trivial baseline, reads only the network's inputs, is batch-independent; the
same-time ladder, the 768 x 512 timing frame and the commands around them."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from dsgen.assess import timing
from dsgen.assess.baselines import BASELINES, BaselineSpec, Frame, for_effect, get_baseline
from dsgen.assess.baselines.common import pixel_centres, project
from dsgen.assess.evaluate import method, score
from dsgen.cli import app
from dsgen.effects import EFFECTS, RENDERED
from dsgen.learn.loader import ShardDataset
from dsgen.storage import manifest

pytestmark = pytest.mark.heavy  # its module fixtures render test scenes of every effect

CLASSIC = [s for s in BASELINES.values() if s.name != "trivial"]
ADVANTAGE = 0.001
"""A classic shader must beat the trivial baseline by at least this much mean SSIM."""


def run(*args: str):
    return CliRunner().invoke(app, list(args))


@pytest.fixture(scope="module")
def test_sets(tmp_path_factory, mi) -> dict:
    """A small rendered test split per effect with a classic shader: the 4 built-in test scenes,
    2 views each, 96 px, the network inputs and mask stored (as a user's data set)."""
    from dsgen.pipeline.plan import RenderConfig
    from dsgen.pipeline.run import render_dataset

    root = tmp_path_factory.mktemp("bl")
    out = {}
    for effect in sorted({s.effect for s in CLASSIC}):
        cfg = RenderConfig(
            effect=effect, scenes=("test",), test_views=2, res=96, test_spp=64, shard_size=8
        )
        render_dataset(cfg, root / effect, show_progress=False)
        out[effect] = root / effect
    return out


def _frame(ds, n: int | None = None) -> tuple[Frame, list[np.ndarray]]:
    rows = list(ShardDataset(ds, "test", loop=False, shuffle=0).samples())[:n]
    params = manifest.read(ds).params
    return Frame.of([(a, m) for _, a, _, m in rows], params), [r for _, _, r, _ in rows]


def test_every_effect_has_a_classic_shader():
    assert {s.effect for s in CLASSIC} >= set(RENDERED)


@pytest.mark.parametrize("spec", CLASSIC, ids=lambda s: s.name)
def test_declared_inputs_presets_and_ladder(spec: BaselineSpec):
    effect = EFFECTS[spec.effect]
    assert set(spec.reads) <= {*effect.inputs, "mask"}, "reads buffers the network does not get"
    for preset in spec.presets.values():
        spec.params(**preset)
    assert len(spec.ladder) >= 3
    for rung in spec.ladder:
        spec.params(**rung)


@pytest.mark.parametrize("spec", CLASSIC, ids=lambda s: s.name)
def test_beats_trivial_on_rendered_test_scenes(test_sets, spec: BaselineSpec):
    ds = test_sets[spec.effect]
    meta = manifest.read(ds)
    table, _ = score(ds, "test", [method("trivial", meta), method(spec.name, meta)])
    o = table["overall"]
    assert o[f"{spec.name}_ssim"] > o["trivial_ssim"] + ADVANTAGE, o


@pytest.mark.parametrize("spec", CLASSIC, ids=lambda s: s.name)
def test_shape_range_and_batch_independence(test_sets, spec: BaselineSpec):
    frame, refs = _frame(test_sets[spec.effect], 3)
    p = spec.params()
    together = spec.shade(frame, p)
    assert together.shape == (3, refs[0].shape[-1], *refs[0].shape[:2])
    assert torch.isfinite(together).all()
    for i in range(3):
        one = Frame(
            {k: v[i : i + 1] for k, v in frame.buffers.items()},
            frame.K[i : i + 1],
            frame.to_world[i : i + 1],
            frame.effect_params,
            frame.views[i : i + 1],
        )
        torch.testing.assert_close(spec.shade(one, p), together[i : i + 1], atol=1e-5, rtol=1e-5)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("spec", CLASSIC, ids=lambda s: s.name)
def test_cpu_and_cuda_agree(test_sets, spec: BaselineSpec):
    frame, _ = _frame(test_sets[spec.effect], 2)
    cuda = Frame(
        {k: v.cuda() for k, v in frame.buffers.items()},
        frame.K.cuda(),
        frame.to_world.cuda(),
        frame.effect_params,
        frame.views,
    )
    p = spec.params()
    torch.testing.assert_close(
        spec.shade(cuda, p).cpu(), spec.shade(frame, p), atol=1e-3, rtol=1e-3
    )


def test_trivial_reads_light_only_where_the_network_does(test_sets):
    meta = manifest.read(test_sets["ao"])
    assert not method("trivial", meta).params.light  # even where L is stored (--attributes all)
    frame, refs = _frame(test_sets["ao"], 1)
    frame.buffers["L"] = torch.zeros(1, 3, *refs[0].shape[:2])
    p = dataclasses.replace(method("trivial", meta).params, value=0.5)
    assert torch.all(get_baseline("trivial").shade(frame, p) == 0.5)
    assert method("trivial", manifest.read(test_sets["dof"])).params.light


def test_trivial_is_the_input_light_or_the_mean(test_sets):
    for effect in ("ao", "dof"):
        ds = test_sets[effect]
        meta = manifest.read(ds)
        table, rows = score(ds, "test", [method("trivial", meta)], sheet=1)
        image = rows[0][1][f"trivial:{meta.reference_name}"]
        if effect == "dof":
            np.testing.assert_array_equal(image, rows[0][1]["L"])
        else:
            refs = [r for _, _, r, _ in ShardDataset(ds, "test", loop=False).samples()]
            assert np.allclose(image, np.mean([r.mean() for r in refs]))


def test_unknown_and_mismatched_methods_are_refused(test_sets):
    meta = manifest.read(test_sets["ao"])
    with pytest.raises(ValueError, match="unknown baseline 'hbo'; known: trivial"):
        get_baseline("hbo")
    other = next(s for s in CLASSIC if s.effect != "ao")
    with pytest.raises(ValueError, match=f"is for effect '{other.effect}'"):
        method(other.name, meta)
    ao = for_effect("ao")[1]
    with pytest.raises(ValueError, match="has no preset 'fast'"):
        method(ao.name, meta, preset="fast")
    with pytest.raises(ValueError, match="has no parameter 'nope'"):
        method(ao.name, meta, {"nope": "1"})


# ---------------- same time ----------------


@dataclass(frozen=True)
class SleepParams:
    ms: float = 1.0


def _sleeper() -> BaselineSpec:
    def shade(frame, p):
        time.sleep(p.ms / 1e3)
        return frame.buffers["mask"]

    ladder = tuple({"ms": v} for v in (5.0, 20.0, 60.0, 200.0))
    return BaselineSpec("sleep", "ao", "-", "sleeps", SleepParams, shade, ("mask",), {}, ladder)


def _sleep(ms: float):
    return lambda: time.sleep(ms / 1e3)


def test_same_time_picks_the_dearest_setting_within_budget(test_sets):
    frame, _ = _frame(test_sets["ao"], 1)
    spec = _sleeper()
    got = timing.same_time(_sleep(100), {"sleep": (spec, SleepParams())}, frame, rounds=3)
    assert 100 <= got["network_ms"] < 130
    m = got["methods"]["sleep"]
    assert m["params"] == {"ms": 60.0} and m["within_budget"] and m["ms"] <= got["network_ms"]
    assert [r["params"]["ms"] for r in m["ladder"]] == [5, 20, 60, 200]
    none = timing.same_time(_sleep(1), {"sleep": (spec, SleepParams())}, frame, rounds=3)
    m = none["methods"]["sleep"]
    assert m["params"] == {"ms": 5.0} and not m["within_budget"]
    assert len(m["ladder"]) == 1  # dearer settings are not timed once one is over


def test_same_time_takes_medians_of_interleaved_rounds(test_sets):
    """A network call slowed once (the machine busy for a moment) moves neither its time nor the
    choice; every walked setting is timed once per round, beside the network."""
    frame, _ = _frame(test_sets["ao"], 1)
    calls: list[float] = []
    pauses = iter([30, 30, 400, 30, 30, 30])  # warm-up, first pass, then rounds: one spike

    def network():
        calls.append(time.perf_counter())
        time.sleep(next(pauses) / 1e3)

    spec = _sleeper()
    got = timing.same_time(network, {"sleep": (spec, SleepParams())}, frame, rounds=5)
    assert len(calls) == 6 and 30 <= got["network_ms"] < 60
    m = got["methods"]["sleep"]
    assert m["params"] == {"ms": 20.0} and m["within_budget"]
    assert [r["params"]["ms"] for r in m["ladder"]] == [5, 20, 60]
    assert got["busy_cores"] >= 0


def test_interleaved_timing_runs_each_call_once_per_round_and_takes_medians():
    """Calls alternate round by round after one warm-up each; one slow call moves no median."""
    order: list[str] = []
    pauses = {"a": iter([5, 5, 300, 5]), "b": iter([20] * 4)}

    def call(name: str):
        def fn():
            order.append(name)
            time.sleep(next(pauses[name]) / 1e3)

        return fn

    got = timing.interleaved_ms({"a": call("a"), "b": call("b")}, torch.device("cpu"), rounds=3)
    assert order == ["a", "b"] * 4
    assert 5 <= got["a"] < 30 and 20 <= got["b"] < 45, got


def test_timing_frame_keeps_positions_on_their_pixels(test_sets):
    frame, _ = _frame(test_sets["ao"], 1)
    big = timing.resize_frame(frame)
    assert big.shape == (1, timing.HEIGHT, timing.WIDTH)
    m = big.mask[:, 0]
    xy = project(big["Ps"], big.K)
    # nearest resampling by s = 8 (x) and 16/3 (y): a pixel shows its source pixel's Ps, whose
    # centre lies within s/2 + 1/2 of it; a wrong K scale would be off by tens of pixels
    err = (xy - pixel_centres(timing.HEIGHT, timing.WIDTH)).abs()
    for axis, s in ((0, timing.WIDTH / 96), (1, timing.HEIGHT / 96)):
        assert s / 2 - 1 < float(err[:, axis][m].max()) <= s / 2 + 0.5 + 1e-3


# ---------------- commands ----------------


def test_baselines_command_lists_every_method():
    r = run("baselines")
    assert r.exit_code == 0, r.output
    for spec in BASELINES.values():
        assert spec.name in r.output
    assert "--preset paper" in r.output and "same-time ladder" in r.output


def test_baseline_command_scores_and_writes_images(test_sets, tmp_path):
    spec = for_effect("ao")[1]
    r = run("baseline", str(test_sets["ao"]), "--method", spec.name, "--out", str(tmp_path / "o"))
    assert r.exit_code == 0, r.output
    assert "overall" in r.output
    table = json.loads((tmp_path / "o" / f"{spec.name}-test.json").read_text())
    assert table["overall"]["samples"] == 8
    assert len(list((tmp_path / "o").glob(f"*.{spec.name}.exr"))) == 8
    assert (tmp_path / "o" / f"{spec.name}-test.png").is_file()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--method", "hbo"], "unknown baseline 'hbo'"),
        (["--method", "fxaa"], "is for effect 'aa'"),
        (["--method", "gtao", "--param", "slices"], "--param expects NAME=VALUE"),
        (["--method", "gtao", "--preset", "nope"], "has no preset 'nope'"),
    ],
)
def test_baseline_command_bad_input(test_sets, tmp_path, args, message):
    r = run("baseline", str(test_sets["ao"]), *args, "--out", str(tmp_path / "o"))
    assert r.exit_code == 2 and message in r.output, r.output
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--baseline", "gtao", "--baseline", "hbao", "--param", "slices=8"], "name the method"),
        (["--baseline", "gtao", "--param", "ssgi.steps=2"], "'ssgi' is not among the --baseline"),
        (["--baseline", "gtao", "--param", "gtao.slices"], "--param expects NAME=VALUE"),
        (["--baseline", "ssdo"], "is for effect 'do'"),
    ],
)
def test_evaluate_command_bad_baseline_settings(test_sets, tmp_path, args, message):
    r = run("evaluate", str(tmp_path / "run"), str(test_sets["ao"]), *args)
    assert r.exit_code == 2 and message in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1 and "Traceback" not in r.output


def test_evaluate_same_time_and_report(tmp_path, mi):
    from dsgen.learn.train import TrainConfig, train
    from dsgen.pipeline.plan import RenderConfig
    from dsgen.pipeline.run import render_dataset

    ds = tmp_path / "ao"
    cfg = RenderConfig(
        effect="ao",
        scenes=("room", "temple"),
        views=2,
        test_views=2,
        val_fraction=0.0,
        res=32,
        spp=8,
        test_spp=16,
    )
    render_dataset(cfg, ds, show_progress=False)
    train(TrainConfig(data=str(ds), out=str(tmp_path / "r"), steps=3, batch_size=2), False, False)
    r = run("evaluate", str(tmp_path / "r"), str(ds), "--baseline", "all", "--same-time")
    assert r.exit_code == 0, r.output
    table = json.loads((tmp_path / "r/eval-test.json").read_text())
    timed = table["same_time"]
    assert timed["frame"] == [768, 512] and timed["network_ms"] > 0
    classic = [s.name for s in for_effect("ao") if s.name != "trivial"]
    assert set(timed["methods"]) == set(classic)
    for name in classic:
        m = timed["methods"][name]
        assert m["ms"] <= timed["network_ms"] or not m["within_budget"]
        assert table["methods"][name] == m["params"]  # scored with the setting it was timed at
        assert f"{name}_ssim" in table["overall"]
    r = run("report", str(tmp_path / "r"))
    assert r.exit_code == 0, r.output
    line = r.output.splitlines()[2]
    assert line.startswith("| ao | Ns, Ps | yes | 8 | 6 | 3 | 71,089 |") and "| 0.805 | 9 |" in line
    r = run("report", str(tmp_path))
    assert r.exit_code == 2 and "has no eval-test.json" in r.output
