"""The training loop on real shards: every effect trains two steps, resumes, overfits a handful
of samples, evaluates, shades one sample and exports to ONNX."""

from __future__ import annotations

import itertools
import json
import os
import sys

import numpy as np
import pytest
import torch

from dsgen import augment
from dsgen.effects import EFFECTS, RENDERED
from dsgen.learn import train as train_mod
from dsgen.learn.loader import ShardDataset, examples
from dsgen.learn.runs import load_model
from dsgen.learn.train import TrainConfig, train
from dsgen.sample import decode
from dsgen.storage.shards import read_samples
from tests.helpers import ball, ground, tiny, write_recipe

pytestmark = pytest.mark.heavy  # its module fixture renders a data set of every effect


@pytest.fixture(scope="module")
def recipe(tmp_path_factory):
    d = tmp_path_factory.mktemp("tr")
    balls = [ball(0.45, [x, 0.45, z]) for x, z in ((-0.8, 0.0), (0.7, -0.5), (0.2, 0.9))]
    meshes = {"floor.obj": ground(), **{f"ball{i}.ply": b for i, b in enumerate(balls)}}
    return write_recipe(d, "tr", "train", meshes), write_recipe(d, "tt", "test", meshes)


@pytest.fixture(scope="module")
def datasets(recipe, tmp_path_factory, mi):
    from dsgen.pipeline.run import render_dataset

    root = tmp_path_factory.mktemp("trds")
    out = {}
    for name in RENDERED:
        cfg = tiny(recipe, name, views=4, test_views=2, val_fraction=0.25, shard_size=2)
        render_dataset(cfg, root / name, show_progress=False)
        out[name] = root / name
    return out


@pytest.mark.parametrize("name", list(RENDERED))
def test_every_effect_trains_two_steps_and_resumes(datasets, tmp_path, name):
    cfg = TrainConfig(
        data=str(datasets[name]),
        out=str(tmp_path / "run"),
        steps=2,
        batch_size=2,
        checkpoint_every=1,
        val_every=1,
        val_batches=1,
    )
    last = train(cfg, show_progress=False)
    assert last["step"] == 2 and np.isfinite(last["loss"])
    state = torch.load(tmp_path / "run/checkpoint.pt", weights_only=True)
    assert state["step"] == 2
    saved = json.loads((tmp_path / "run/config.json").read_text())
    spec = EFFECTS[name]
    assert (saved["u0"], saved["levels"], saved["kernel"]) == (spec.u0, spec.levels, spec.kernel)
    with pytest.raises(ValueError, match="holds a run already; pass --resume"):
        train(cfg, show_progress=False)
    more = TrainConfig(**{**cfg.__dict__, "steps": 4})
    assert train(more, resume=True, show_progress=False)["step"] == 4
    rows = [json.loads(line) for line in (tmp_path / "run/metrics.jsonl").read_text().splitlines()]
    assert {r["split"] for r in rows} == {"train", "val"} and rows[-1]["step"] == 4


@pytest.mark.parametrize(
    ("precision", "device", "bf16", "said"),
    [
        ("auto", "cpu", True, ("bf16", "--precision auto: this CPU has BF16")),
        ("auto", "cpu", False, ("fp32", "--precision auto: this CPU has no BF16")),
        ("auto", "cuda", False, ("fp16", "--precision auto on CUDA")),
        ("bf16", "cpu", False, ("bf16", "--precision")),
    ],
)
def test_precision_auto_follows_the_hardware(monkeypatch, precision, device, bf16, said):
    """'auto' is bf16 only where the CPU has it natively (emulated bf16 is slower than fp32), fp16
    on CUDA; an explicit choice is kept; the trainer's autocast dtype follows the same choice."""
    monkeypatch.setattr(train_mod, "cpu_has_bf16", lambda: bf16)
    dev = torch.device(device)
    assert train_mod.precision_choice(precision, dev) == said
    dtypes = {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}
    assert train_mod.AUTOCAST[train_mod.precision_choice(precision, dev)[0]] is dtypes[said[0]]


def test_training_refits_its_threads_when_load_arrives(datasets, tmp_path, monkeypatch, capfd):
    """Chosen on a quiet machine, the count drops when other work turns up mid-run: said on
    stderr with the step, and every train row records the count it ran at; the precision is
    said and recorded too."""
    from dsgen import threads

    if threads.cores() < 2:
        pytest.skip("one core: no count to drop to")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    monkeypatch.setattr(threads, "others_busy", lambda window_s=0.2: 0.0)  # quiet at the start
    monkeypatch.setattr(threads.Watch, "others", lambda self: 9.0)  # then busy
    monkeypatch.setattr(threads, "REFIT_S", 0.0)
    monkeypatch.setattr(train_mod, "cpu_has_bf16", lambda: False)  # and the precision is said
    cfg = TrainConfig(data=str(datasets["ao"]), out=str(tmp_path / "run"), steps=20, batch_size=2)
    train(cfg, show_progress=False)
    err = capfd.readouterr().err
    assert f"train: {threads.cores()} CPU threads (other processes use 0.0 of" in err
    assert "train: fp32 (--precision auto: this CPU has no BF16)" in err.splitlines()
    assert "train: 1 CPU threads (other processes use 9.0 of" in err and "from step 1\n" in err
    rows = [json.loads(line) for line in (tmp_path / "run/metrics.jsonl").read_text().splitlines()]
    assert [r["threads"] for r in rows if r["split"] == "train"] == [1, 1]
    assert {r["precision"] for r in rows if r["split"] == "train"} == {"fp32"}
    saved = json.loads((tmp_path / "run/config.json").read_text())
    assert saved["threads"] == 0  # the count follows the load, in a resumed run too


def test_a_handful_of_samples_is_learned(datasets, tmp_path):
    """200 steps on the AO train split (a few 16x16 views) cut the training DSSIM far down."""
    from dsgen.learn.losses import dssim

    cfg = TrainConfig(
        data=str(datasets["ao"]),
        out=str(tmp_path / "fit"),
        steps=200,
        batch_size=3,
        checkpoint_every=200,
        val_every=1000,
        seed=1,
    )
    ds = ShardDataset(datasets["ao"], "train", loop=False, shuffle=0)
    batch = list(ds)
    x = torch.stack([b[0] for b in batch])
    y = torch.stack([b[1] for b in batch])
    torch.manual_seed(1)
    from dsgen.effects import EFFECTS
    from dsgen.learn.runs import build

    untrained = build(cfg.resolved(), EFFECTS["ao"].layout)
    with torch.no_grad():
        before = float(dssim(untrained(x), y).mean())
    train(cfg, show_progress=False)
    model = load_model(tmp_path / "fit").model
    with torch.no_grad():
        after = float(dssim(model(x), y).mean())
    assert after < 0.5 * before, (before, after)


@pytest.mark.parametrize("effect", ["dof", "mb"])  # mb: motion F is computed, not reordered
def test_online_augmentation_gives_the_baked_tensors(datasets, tmp_path, effect):
    """The loader's online transform gives exactly the tensors of `dsgen augment`'s baked
    samples (reordered buffers exact, motion rounded as a shard stores it)."""
    from dsgen.datasets.augmenting import augment_dataset

    augment_dataset(datasets[effect], tmp_path / "six", show_progress=False)
    layout = EFFECTS[effect].layout
    base = {k: decode(m) for k, m in read_samples(datasets[effect] / "train/tr-000000.tar")}
    baked = {k: decode(m) for k, m in read_samples(tmp_path / "six/train/tr-000000.tar")}
    for key, (arrays, ref, meta) in base.items():
        for name in augment.PAPER_SIX:
            both, _ = augment.transform({**arrays, "RGB": ref}, meta, name)
            ref_t = both.pop("RGB")
            b_arrays, b_ref, _ = baked[key if name == "id" else f"{key}-{name}"]
            for (x1, y1), (x2, y2) in zip(
                examples(layout, both, ref_t), examples(layout, b_arrays, b_ref), strict=True
            ):
                assert torch.equal(x1, x2) and torch.equal(y1, y2)


def test_loader_splits_shards_across_ranks(datasets, monkeypatch):
    keys = {}
    for rank in (0, 1):
        monkeypatch.setenv("RANK", str(rank))
        monkeypatch.setenv("WORLD_SIZE", "2")
        ds = ShardDataset(datasets["ao"], "train", loop=False)  # shuffled shard order
        keys[rank] = [k for k, *_ in ds.samples()]
    assert keys[0] and keys[1] and not set(keys[0]) & set(keys[1])
    assert len(keys[0]) + len(keys[1]) == 3  # 4 views, val fraction 0.25


def test_a_seeds_stream_is_no_other_seeds_stream_from_a_later_step(datasets):
    """The batches of seed 200 are not seed 0's from its checkpoint at step 200 (a stream once
    keyed by seed + step), and a (seed, start) pair gives the same batches every time."""

    def stream(seed: int, start: int) -> list[torch.Tensor]:
        ds = ShardDataset(datasets["gi"], "train", True, seed, crop=8, start=start)
        return [x for x, _ in itertools.islice(iter(ds), 6)]

    def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
        return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))

    assert same(stream(0, 200), stream(0, 200))
    assert not same(stream(0, 200), stream(200, 0))
    assert not same(stream(0, 0), stream(1, 0))
    assert not same(stream(0, 0), stream(0, 200))


def test_evaluate_shade_and_export(datasets, tmp_path):
    import onnxruntime

    from dsgen.assess.evaluate import evaluate, export_onnx, method, predict, shade
    from dsgen.storage import exr, manifest

    train(
        TrainConfig(data=str(datasets["dof"]), out=str(tmp_path / "r"), steps=3, batch_size=2),
        show_progress=False,
    )
    trivial = method("trivial", manifest.read(datasets["dof"]))
    table = evaluate(tmp_path / "r", datasets["dof"], "test", [trivial])
    assert table["overall"]["samples"] == 2 and set(table["scenes"]) == {"tt"}
    o = table["overall"]
    assert -1 <= o["ssim"] <= 1 and o["dssim"] == pytest.approx((1 - o["ssim"]) / 2)
    assert 0.5 < o["trivial_ssim"] <= 1  # L is the sharp version of the blurred reference
    assert (tmp_path / "r/eval-test.png").exists() and (tmp_path / "r/eval-test.json").exists()

    (key, members), *_ = list(read_samples(datasets["dof"] / "test/tt-000000.tar"))
    (tmp_path / "a.exr").write_bytes(members["attrs.exr"])
    shade(tmp_path / "r", tmp_path / "a.exr", tmp_path / "out.exr")
    net = load_model(tmp_path / "r")
    model, layout = net.model, net.layout
    arrays, ref, _ = decode(members)
    from dsgen.schema import REFERENCES

    got = exr.decode([REFERENCES["RGB"]], (tmp_path / "out.exr").read_bytes())["RGB"]
    want = predict(model, layout, arrays, ref).astype(np.float16).astype(np.float32)
    np.testing.assert_array_equal(got, want)

    path = export_onnx(tmp_path / "r", tmp_path / "dof.onnx")
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for h, w in ((32, 48), (100, 100), (37, 53), (1, 1)):  # the padding is in the graph
        x = torch.randn(2, layout.in_channels, h, w)
        (onnx_out,) = session.run(None, {"attributes": x.numpy()})
        with torch.no_grad():
            np.testing.assert_allclose(onnx_out, model(x).numpy(), rtol=1e-4, atol=1e-5)
        assert onnx_out.shape == (2, 1, h, w)


def test_export_names_its_inputs_and_warns_of_nothing(datasets, tmp_path):
    """metadata_props name the input channels in order, mono or RGB and the size rule; no
    TracerWarning (nor any other) on export."""
    import warnings

    import onnx

    from dsgen.assess.evaluate import export_onnx

    cfg = TrainConfig(data=str(datasets["gi"]), out=str(tmp_path / "g"), steps=1, batch_size=2)
    train(cfg, show_progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        path = export_onnx(tmp_path / "g", tmp_path / "g.onnx")
    props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert props["dsgen.effect"] == "gi" and props["dsgen.mono"] == "true"
    assert props["dsgen.input_channels"] == "Ns.X,Ns.Y,Ns.Z,Ps.X,Ps.Y,Ps.Z,Ldiff.<c>"
    assert (
        props["dsgen.output_channels"] == "<c>"
        and "once per colour channel" in props["dsgen.usage"]
    )
    assert f"multiples of {2 ** (EFFECTS['gi'].levels - 1)}" in props["dsgen.size"]
    (key, members), *_ = read_samples(datasets["gi"] / "test/tt-000000.tar")
    arrays, ref, _ = decode(members)
    examples_ = examples(EFFECTS["gi"].layout, arrays, ref)
    assert len(examples_) == 3 and examples_[0][0].shape[0] == 7  # one pass per R, G, B


def test_a_run_folder_works_without_its_data_set(datasets, tmp_path):
    """Copied elsewhere with its data set gone, a run exports, shades and reports; evaluate
    scores it on another data set of its effect."""
    import shutil

    from typer.testing import CliRunner

    from dsgen.cli import app
    from dsgen.pipeline.run import render_dataset

    data = tmp_path / "data"
    shutil.copytree(datasets["ao"], data)
    cfg = TrainConfig(data=str(data), out=str(tmp_path / "r"), steps=2, batch_size=2)
    train(cfg, show_progress=False)
    saved = json.loads((tmp_path / "r/config.json").read_text())
    assert saved["effect"] == "ao" and saved["layout"]["input_channels"][0] == "Ns.X"
    (key, members), *_ = read_samples(data / "test/tt-000000.tar")
    (tmp_path / "a.exr").write_bytes(members["attrs.exr"])
    shutil.move(tmp_path / "r", tmp_path / "moved")
    shutil.rmtree(data)
    cli = CliRunner()
    run = str(tmp_path / "moved")
    for args in (
        ("export", run, "--out", str(tmp_path / "m.onnx")),
        ("shade", run, str(tmp_path / "a.exr"), "--out", str(tmp_path / "o.exr")),
    ):
        result = cli.invoke(app, list(args))
        assert result.exit_code == 0, result.output
    os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")
    import cv2

    from dsgen.schema import REFERENCES
    from dsgen.storage import exr

    shaded = exr.decode([REFERENCES["AO"]], (tmp_path / "o.exr").read_bytes())["AO"]
    seen = cv2.imread(str(tmp_path / "o.exr"), cv2.IMREAD_UNCHANGED)  # a shade output, too
    np.testing.assert_array_equal(seen, shaded[..., 0])
    other = tmp_path / "other"
    cfg = tiny(recipe_of(datasets), "ao", views=2, test_views=1, seed=5)
    render_dataset(cfg, other, show_progress=False)
    result = cli.invoke(app, ["evaluate", run, str(other)])
    assert result.exit_code == 0, result.output
    result = cli.invoke(app, ["report", run])
    assert result.exit_code == 0 and "| ao |" in result.output, result.output


def recipe_of(datasets) -> tuple[str, ...]:
    """The recipes the module's data sets were rendered from."""
    return tuple(json.loads((datasets["ao"] / "render.json").read_text())["scenes"])


def test_colour_inputs_are_not_conditioned(datasets):
    """dof reads DfocalB, Ds and L (mono: one channel): L keeps the identity whatever its
    range, the geometric channels get their own mean and deviation."""
    from dsgen.learn.loader import input_statistics

    layout = EFFECTS["dof"].layout
    assert layout.colour_channels() == [False, False, True]
    assert EFFECTS["ao"].layout.colour_channels() == [False] * 6
    shift, scale = input_statistics(datasets["dof"])
    assert float(shift[2]) == 0.0 and float(scale[2]) == 1.0
    assert float(shift[1]) > 0 and float(scale[1]) != 1.0  # Ds: depth in front of the camera


def test_input_statistics_are_kept_in_the_network_and_the_onnx_graph(datasets, tmp_path):
    import onnxruntime

    from dsgen.assess.evaluate import export_onnx
    from dsgen.learn.loader import input_statistics

    ds = datasets["ao"]
    shift, scale = input_statistics(ds)
    # by hand: mean and deviation of each input channel over the train split's surface pixels
    data = ShardDataset(ds, "train", loop=False, shuffle=0)
    xs = [
        x[:, torch.from_numpy(a["mask"][..., 0] > 0)]
        for _, a, r, _ in data.samples()
        for x, _ in examples(data.layout, a, r)
    ]
    pixels = torch.cat(xs, 1).double()
    torch.testing.assert_close(shift, pixels.mean(1).float(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(scale, pixels.std(1, correction=0).float(), rtol=1e-4, atol=1e-6)
    assert shift[5] > 0 and bool((scale[:3] <= 1).all())  # depth in front; unit normals

    cfg = TrainConfig(
        data=str(ds), out=str(tmp_path / "n"), steps=2, batch_size=2, normalise="stats"
    )
    train(cfg, show_progress=False)
    net = load_model(tmp_path / "n")
    model, layout = net.model, net.layout
    torch.testing.assert_close(model.in_shift, shift)
    torch.testing.assert_close(model.in_scale, scale)
    x = torch.randn(1, layout.in_channels, 32, 32) * 3
    with torch.no_grad():
        raw = model(x)
        model.in_shift.zero_(), model.in_scale.fill_(1.0)
        assert not torch.allclose(raw, model(x))  # the conditioning is part of the forward pass
    path = export_onnx(tmp_path / "n", tmp_path / "n.onnx")
    model = load_model(tmp_path / "n").model
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (out,) = session.run(None, {"attributes": x.numpy()})
    np.testing.assert_allclose(out, raw.numpy(), rtol=1e-4, atol=1e-5)


def test_checkpoints_without_conditioning_load_as_identity(datasets, tmp_path):
    cfg = TrainConfig(data=str(datasets["ao"]), out=str(tmp_path / "o"), steps=1, batch_size=2)
    train(cfg, show_progress=False)
    state = torch.load(tmp_path / "o/checkpoint.pt", weights_only=True)
    for k in ("in_shift", "in_scale"):
        del state["model"][k]
    torch.save(state, tmp_path / "o/checkpoint.pt")
    model = load_model(tmp_path / "o", checkpoint="last").model
    assert float(model.in_shift.abs().max()) == 0 and float(model.in_scale.min()) == 1
    del state["model"]["out.conv.bias"]
    torch.save(state, tmp_path / "o/checkpoint.pt")
    with pytest.raises(ValueError, match="does not fit the network"):
        load_model(tmp_path / "o", checkpoint="last")


def test_random_crops_cut_input_and_target_alike(datasets):
    full = ShardDataset(datasets["gi"], "train", loop=False, shuffle=0)
    crops = ShardDataset(datasets["gi"], "train", loop=False, shuffle=0, crop=8)
    seen = 0
    for (x, y), (xf, yf) in zip(crops, full, strict=True):  # shuffle 0: the same order
        assert x.shape[-2:] == (8, 8) and y.shape[-2:] == (8, 8)
        # the window's position in the full example is the same for input and target
        hits = [
            (i, j)
            for i in range(xf.shape[-2] - 7)
            for j in range(xf.shape[-1] - 7)
            if torch.equal(xf[..., i : i + 8, j : j + 8], x)
        ]
        assert hits and any(torch.equal(yf[..., i : i + 8, j : j + 8], y) for i, j in hits)
        seen += 1
    assert seen == 9  # 3 train views (4, val fraction 0.25), gi mono: 3 examples each


def test_cosine_schedule_ends_at_zero_and_bad_options_are_refused(datasets, tmp_path):
    cfg = TrainConfig(
        data=str(datasets["ao"]),
        out=str(tmp_path / "c"),
        steps=4,
        batch_size=2,
        optimiser="adam",
        lr=1e-3,
        schedule="cosine",
    )
    train(cfg, show_progress=False)
    state = torch.load(tmp_path / "c/checkpoint.pt", weights_only=True)
    assert state["optimiser"]["param_groups"][0]["lr"] == pytest.approx(0.0, abs=1e-12)
    for name, value, message in (
        ("schedule", "step", "--schedule must be one of constant, cosine"),
        ("normalise", "yes", "--normalise must be one of none, stats"),
        ("crop", -1, "--crop must be >= 0 pixels"),
        ("precision", "fp8", "--precision must be one of auto, fp32, bf16, fp16"),
        ("cache_mb", -1, "--cache-mb must be >= 0"),
    ):
        with pytest.raises(ValueError, match=message):
            TrainConfig(data=str(datasets["ao"]), out="x", **{name: value}).resolved()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--normalise", "yes"], "--normalise 'yes' is not one of 'none', 'stats'"),
        (["--schedule", "step"], "--schedule 'step' is not one of 'constant', 'cosine'"),
        (["--crop", "-4"], "--crop must be >= 0 pixels"),
        (["--crop", "5"], "0 or >= 8 (the DSSIM window), got 5"),
        (["--precision", "fp16", "--device", "cpu"], "--precision fp16 needs a CUDA device"),
        (["--precision", "fp8"], "--precision 'fp8' is not one of 'auto', 'fp32', 'bf16', 'fp16'"),
        (["--init", "xavier"], "--init 'xavier' is not one of 'he', 'torch'"),
        (["--lr", "0"], "--lr must be a finite number > 0, got 0.0"),
        (["--lr", "nan"], "--lr must be a finite number > 0, got nan"),
        (["--lr", "inf"], "--lr must be a finite number > 0, got inf"),
        (["--u0", "0"], "--u0 must be >= 1, got 0"),
        (["--levels", "0"], "--levels must be >= 1, got 0"),
        (["--kernel", "0"], "--kernel must be >= 1, got 0"),
        (["--kernel", "4"], "an odd kernel"),
        (["--levels", "30"], "would be padded to 536870912 px; expected at most 7 levels"),
        (["--checkpoint-every", "0"], "--checkpoint-every must be >= 1, got 0"),
        (["--val-every", "-5"], "--val-every must be >= 1, got -5"),
        (["--loader-workers", "-1"], "--loader-workers must be >= 0, got -1"),
        (["--device", "tpu"], "--device 'tpu' is not one of 'auto', 'cpu', 'cuda'"),
        (["--cache-mb", "-1"], "--cache-mb must be >= 0, got -1"),
        (["--augment", "sideways"], "--augment 'sideways' is not one of 'auto', 'none', 'online'"),
    ],
)
def test_train_command_refuses_bad_options(datasets, tmp_path, args, message):
    from typer.testing import CliRunner

    from dsgen.cli import app

    r = CliRunner().invoke(app, ["train", str(datasets["ao"]), "--out", str(tmp_path / "r"), *args])
    assert r.exit_code == 2 and message in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_cached_epochs_are_the_decoded_samples_and_read_only(datasets):
    """The in-memory cache gives every epoch exactly what decoding the shards gives."""
    plain = ShardDataset(datasets["dof"], "train", loop=False, shuffle=0)
    cached = ShardDataset(datasets["dof"], "train", loop=False, shuffle=0, cache_mb=64)
    for epoch in (0, 1, 2):
        pairs = list(zip(plain.samples(epoch), cached.samples(epoch), strict=True))
        assert pairs
        for (k1, a1, r1, m1), (k2, a2, r2, m2) in pairs:
            assert k1 == k2 and m1 == m2 and np.array_equal(r1, r2)
            assert a1.keys() == a2.keys() and all(np.array_equal(a1[n], a2[n]) for n in a1)
            assert not r2.flags.writeable
    assert cached._cached_bytes > 0 and len(cached._cache) == len(cached.shards)
    tiny_budget = ShardDataset(datasets["dof"], "train", loop=False, shuffle=0, cache_mb=0)
    list(tiny_budget.samples())
    assert not tiny_budget._cache
    x, y = next(iter(cached))
    x += 1  # examples never share memory with the cached buffers
    assert np.array_equal(next(cached.samples())[2], next(plain.samples())[2])


def test_bf16_training_on_cpu_runs_and_stays_close_to_fp32(datasets, tmp_path):
    """bf16 autocast changes rounding, not the result: two Adam steps give nearly the same loss."""
    losses = {}
    for precision in ("fp32", "bf16"):
        cfg = TrainConfig(
            data=str(datasets["ao"]),
            out=str(tmp_path / precision),
            steps=2,
            batch_size=2,
            optimiser="adam",
            lr=1e-3,
            device="cpu",
            precision=precision,
            val_every=10**6,
        )
        losses[precision] = train(cfg, show_progress=False)["loss"]
    assert np.isfinite(losses["bf16"])
    assert losses["bf16"] == pytest.approx(losses["fp32"], rel=0.05)


def test_a_resumed_run_keeps_its_recipe_and_refuses_a_different_one(datasets, tmp_path):
    """--resume continues with the run's own settings, whatever today's defaults are; a recipe
    setting given now that differs is one clear error, before anything is written."""
    base = dict(data=str(datasets["ao"]), out=str(tmp_path / "r"), batch_size=2, val_every=10**6)
    train(TrainConfig(**base, steps=2, optimiser="adadelta", normalise="none"), show_progress=False)
    saved = json.loads((tmp_path / "r/config.json").read_text())
    for old_only in ("normalise", "crop", "schedule", "init"):  # a config from before them
        saved.pop(old_only)
    (tmp_path / "r/config.json").write_text(json.dumps(saved))
    last = train(TrainConfig(**base, steps=3), resume=True, show_progress=False)
    assert last["step"] == 3
    cfg = json.loads((tmp_path / "r/config.json").read_text())
    assert (cfg["optimiser"], cfg["normalise"], cfg["crop"], cfg["schedule"], cfg["steps"]) == (
        "adadelta",
        "none",
        0,
        "constant",
        3,
    )
    model = load_model(tmp_path / "r").model
    assert float(model.in_scale.min()) == float(model.in_scale.max()) == 1.0  # identity kept
    before = (tmp_path / "r/config.json").read_bytes()
    with pytest.raises(ValueError, match="was trained with --optimiser adadelta \\(now sgd\\)"):
        train(TrainConfig(**base, steps=4, optimiser="sgd"), resume=True, show_progress=False)
    assert (tmp_path / "r/config.json").read_bytes() == before


def test_augment_auto_is_online_for_base_samples_and_refused_on_baked_data(datasets, tmp_path):
    from dsgen.datasets.augmenting import augment_dataset

    base = dict(out=str(tmp_path / "x"))
    assert TrainConfig(data=str(datasets["ao"]), **base).resolved().augment == "online"
    baked = tmp_path / "baked"
    augment_dataset(datasets["ao"], baked, show_progress=False)
    assert TrainConfig(data=str(baked), **base).resolved().augment == "none"
    with pytest.raises(ValueError, match="is augmented already .*use --augment none"):
        TrainConfig(data=str(baked), augment="online", **base).resolved()
    assert TrainConfig(data=str(baked), optimiser="adadelta", **base).resolved().lr == 1.0


def test_the_train_command_has_the_trainers_defaults():
    """One recipe: every `dsgen train` option defaults to the TrainConfig field it fills."""
    import dataclasses
    import inspect

    from dsgen.cli import train_cmd

    params = inspect.signature(train_cmd).parameters
    fields = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    shared = set(params) & {n for n, d in fields.items() if d is not dataclasses.MISSING}
    assert shared >= {"optimiser", "lr", "normalise", "crop", "schedule", "init", "augment"}
    for name in shared:
        assert params[name].default == fields[name], name


def test_train_command_refuses_to_resume_with_another_recipe(datasets, tmp_path):
    from typer.testing import CliRunner

    from dsgen.cli import app

    out = tmp_path / "r"
    base = ["train", str(datasets["ao"]), "--out", str(out), "--batch-size", "2"]
    assert CliRunner().invoke(app, [*base, "--steps", "1"]).exit_code == 0
    before = (out / "config.json").read_bytes()
    r = CliRunner().invoke(app, [*base, "--steps", "2", "--resume", "--optimiser", "sgd"])
    assert r.exit_code == 2 and "was trained with --optimiser adam (now sgd)" in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1 and (out / "config.json").read_bytes() == before


def test_training_reads_the_manifest_once(datasets, tmp_path, monkeypatch):
    from dsgen.storage import manifest

    reads = []
    read = manifest.read
    monkeypatch.setattr(manifest, "read", lambda *a, **k: reads.append(a) or read(*a, **k))
    cfg = TrainConfig(data=str(datasets["ao"]), out=str(tmp_path / "r"), steps=4, batch_size=2)
    train(cfg, show_progress=False)
    assert len(reads) == 1, reads


def test_tensorboard_logs_validation_rate_and_images(datasets, tmp_path):
    """With tensorboard installed, a run's events hold train loss, samples/s and learning
    rate, val loss and DSSIM, and network-beside-reference images, at the logged steps."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = TrainConfig(
        data=str(datasets["ao"]),
        out=str(tmp_path / "tb"),
        steps=20,
        batch_size=2,
        val_every=10,
        val_batches=1,
    )
    train(cfg, show_progress=False)
    events = EventAccumulator(str(tmp_path / "tb/tensorboard"), size_guidance={"images": 0})
    events.Reload()
    tags = events.Tags()
    for tag in ("train/loss", "train/samples_per_s", "train/lr", "val/loss", "val/dssim"):
        assert [e.step for e in events.Scalars(tag)] == [10, 20], tag
    rows = [json.loads(line) for line in (tmp_path / "tb/metrics.jsonl").read_text().splitlines()]
    val = [r for r in rows if r["split"] == "val"]
    assert [e.value for e in events.Scalars("val/dssim")] == pytest.approx(
        [r["dssim"] for r in val]
    )
    assert events.Scalars("train/lr")[0].value < 3e-3  # cosine decay from Adam's 3e-3
    (image_tag,) = tags["images"]
    shots = events.Images(image_tag)
    assert [s.step for s in shots] == [10, 20] and shots[0].width == 2 * shots[0].height


def test_export_without_onnx_names_the_extra(datasets, tmp_path, monkeypatch):
    from dsgen.assess.evaluate import export_onnx

    cfg = TrainConfig(data=str(datasets["ao"]), out=str(tmp_path / "r"), steps=1, batch_size=2)
    train(cfg, show_progress=False)
    monkeypatch.setitem(sys.modules, "onnx", None)  # import onnx raises ImportError
    with pytest.raises(ValueError, match=r"pip install 'dsgen-deep-shading\[onnx\]'"):
        export_onnx(tmp_path / "r", tmp_path / "r.onnx")
    assert not (tmp_path / "r.onnx").exists()
