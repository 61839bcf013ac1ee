"""Evaluating Deep Shaders and classic screen-space shaders on a split (paper Sec. 4.2 "Testing",
Sec. 5's same-time comparisons): SSIM and DSSIM per scene and overall, optional same-time
budgets at 768 x 512, and a picture of input / network / baselines / reference."""

from __future__ import annotations

import dataclasses
import io
import sys
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from dsgen import threads
from dsgen.assess import timing
from dsgen.assess.baselines import BASELINES, BaselineSpec, Frame, get_baseline
from dsgen.datasets.preview import contact_sheet, save_png
from dsgen.effects import get_effect
from dsgen.effects.base import Layout, make_params
from dsgen.learn.config import pick_device
from dsgen.learn.loader import ShardDataset, examples
from dsgen.learn.losses import ssim
from dsgen.learn.runs import load_model
from dsgen.progress import Bar
from dsgen.schema import ATTRIBUTES, REFERENCES, SPLITS
from dsgen.storage import exr, jsondata, manifest
from dsgen.storage.shards import atomic_write

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

BATCH = 4
"""Samples a baseline shades at once."""


def predict(model, layout: Layout, arrays: dict[str, np.ndarray], ref: np.ndarray) -> np.ndarray:
    """The network's (H, W, C) image for one sample (mono: run once per colour channel)."""
    device = next(model.parameters()).device
    with torch.no_grad():
        outs = [model(x[None].to(device))[0] for x, _ in examples(layout, arrays, ref)]
    return torch.cat(outs, 0).permute(1, 2, 0).cpu().numpy()


def image_ssim(a: np.ndarray, b: np.ndarray) -> float:
    """Mean SSIM over 8 x 8 tiles and channels of two (H, W, C) images."""
    t = lambda x: torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))[None]  # noqa: E731
    return float(ssim(t(a), t(b)))


@dataclass(frozen=True)
class Method:
    """A classic shader with its settings, ready to shade a data set's samples."""

    spec: BaselineSpec
    params: DataclassInstance

    @property
    def name(self) -> str:
        return self.spec.name

    def shade(self, samples: list[tuple[dict, dict]], effect_params: dict, device) -> np.ndarray:
        """(N, H, W, C) float32 images of decoded samples [(arrays, sample json)]."""
        frame = Frame.of(samples, effect_params, device)
        with torch.no_grad():
            out = self.spec.shade(frame, self.params)
        return out.permute(0, 2, 3, 1).float().cpu().numpy()


def method(
    name: str, meta: manifest.Manifest, values: dict | None = None, preset: str | None = None
) -> Method:
    """The baseline `name` for data set `meta`, from its defaults, a named preset and values;
    refuses a method of another effect or one that reads buffers the data set does not store."""
    spec = get_baseline(name)
    effect = meta.effect
    if spec.effect not in (effect, "*"):
        raise ValueError(
            f"baseline {name!r} is for effect {spec.effect!r}, this data set is {effect!r}"
        )
    settings = spec.data_defaults(meta)
    if preset is not None:
        if preset not in spec.presets:
            known = ", ".join(spec.presets) or "none"
            raise ValueError(f"baseline {name!r} has no preset {preset!r}; known: {known}")
        settings.update(spec.presets[preset])
    settings.update(values or {})
    missing = [n for n in spec.reads if n not in meta.attributes]
    if missing:
        raise ValueError(
            f"baseline {name!r} reads {', '.join(missing)}, which '{effect}' data lacks"
        )
    params = make_params(spec, settings)
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if isinstance(value, int) and not isinstance(value, bool) and value > MAX_SETTING:
            raise ValueError(
                f"baseline {name!r} setting {f.name}={value}: expected at most {MAX_SETTING} "
                "(the largest preset or ladder rung of any baseline uses 256)"
            )
    return Method(spec, params)


MAX_SETTING = 1024
"""The largest integer setting (taps, steps, samples, resolution) a baseline accepts: 4x the
largest any preset or ladder rung uses, so that a typo cannot run for hours."""


def _chunks(items: Iterable, n: int) -> Iterator[list]:
    chunk = []
    for item in items:
        chunk.append(item)
        if len(chunk) == n:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def _with_mean(methods: list[Method], ds: ShardDataset, layout_has_l: bool) -> list[Method]:
    """The trivial baseline's constant is the mean of the split's references (one more pass)."""
    if layout_has_l or not any(m.name == "trivial" for m in methods):
        return methods
    mean = float(np.mean([ref.mean() for _, _, ref, _ in ds.samples()]))
    return [
        Method(m.spec, dataclasses.replace(m.params, value=mean)) if m.name == "trivial" else m
        for m in methods
    ]


def _summary(entries: list[dict]) -> dict:
    out: dict[str, float] = {"samples": len(entries)}
    for k in entries[0]:
        v = float(np.mean([e[k] for e in entries]))
        out[k] = v
        out[k.replace("ssim", "dssim")] = (1 - v) / 2
    return out


def score(
    ds: Path,
    split: str,
    methods: list[Method],
    model=None,
    layout: Layout | None = None,
    sheet: int = 4,
    device: str = "cpu",
    images_out: Path | None = None,
    views: str = "base",
) -> tuple[dict, list]:
    """Per-scene and overall SSIM / DSSIM of the network (key 'ssim') and of each method
    ('<name>_ssim') on a split's base views (`views` 'all': their augmented copies too),
    streamed; the contact-sheet rows, one scene after another; optionally every image."""
    check_views(views)
    meta = manifest.read(ds)
    data = ShardDataset(ds, split, loop=False, shuffle=0)
    effect_params = meta.config["params"]
    ref_buffer = REFERENCES[meta.reference_name]
    methods = _with_mean(methods, data, "L" in data.layout.inputs)
    dev = pick_device(device)
    if model is not None:
        if layout is None:
            raise ValueError("score: a network needs its layout")
        model = model.to(dev)
    per_scene: dict[str, list] = {}
    rows: dict[str, list] = {}
    chosen = (s for s in data.samples() if views == "all" or is_base(s[3]))
    for chunk in _chunks(chosen, BATCH):
        shaded = {
            m.name: m.shade([(a, j) for _, a, _, j in chunk], effect_params, dev) for m in methods
        }
        for i, (key, arrays, ref, info) in enumerate(chunk):
            images = (
                {"network": predict(model, layout, arrays, ref)}
                if model is not None and layout is not None  # a model comes with its layout
                else {}
            )
            images.update({m: out[i] for m, out in shaded.items()})
            entry = {
                "ssim" if name == "network" else f"{name}_ssim": image_ssim(img, ref)
                for name, img in images.items()
            }
            per_scene.setdefault(info["scene"], []).append(entry)
            if images_out is not None:
                _write_images(images_out, key, images, ref_buffer)
            if len(rows.setdefault(info["scene"], [])) < sheet:
                shown = "L" if "L" in arrays else data.layout.inputs[0]
                shaded_row = {f"{n}:{ref_buffer.name}": img for n, img in images.items()}
                row = {shown: arrays[shown], "mask": arrays["mask"], **shaded_row}
                rows[info["scene"]].append((key, {**row, ref_buffer.name: ref}))
    if not per_scene:
        kind = "" if views == "all" else "base-view "
        raise ValueError(f"'{ds}' has no {split} {kind}samples")
    table = {
        "split": split,
        "scenes": {s: _summary(e) for s, e in sorted(per_scene.items())},
        "overall": _summary([e for es in per_scene.values() for e in es]),
        "methods": {m.name: dataclasses.asdict(m.params) for m in methods},
        "views": views,
    }
    return table, round_robin(list(rows.values()), sheet)


VIEWS = ("base", "all")


def check_views(views: str) -> None:
    if views not in VIEWS:
        raise ValueError(f"--views must be base or all, got {views!r}")


def is_base(info: dict) -> bool:
    """Whether a sample is a rendered view, not an augmented copy of one."""
    return info.get("augmentation", {}).get("transform", "id") == "id"


def round_robin(groups: list[list], n: int) -> list:
    """Up to `n` items taken one from each group in turn: a sheet of different scenes."""
    out = []
    for i in range(max(map(len, groups), default=0)):
        out += [g[i] for g in groups if i < len(g)]
    return out[:n]


def _write_images(out: Path, key: str, images: dict, ref_buffer) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, img in images.items():
        atomic_write(out / f"{key}.{name}.exr", exr.encode([ref_buffer], {ref_buffer.name: img}))


def same_time_budgets(
    model, layout: Layout, methods: list[Method], ds: Path, split: str, device: str
) -> dict:
    """The network's time for a 768 x 512 frame on `device`, and each method's setting from its
    ladder whose time is closest to it without going over (its params replace the method's)."""
    dev = pick_device(device)
    meta = manifest.read(ds)
    data = ShardDataset(ds, split, loop=False, shuffle=0)
    _, arrays, _, info = next(iter(data.samples()))
    frame = timing.resize_frame(Frame.of([(arrays, info)], meta.config["params"], dev))
    network = timing.network_pass(model, layout.in_channels, layout.per_frame, dev)
    timed = timing.same_time(
        network, {m.name: (m.spec, m.params) for m in methods if m.name != "trivial"}, frame
    )
    if timed["busy_cores"] > threads.BUSY:
        print(
            f"warning: other processes used {timed['busy_cores']:.1f} of {threads.cores()} cores "
            "while timing; the same-time settings follow this machine's load (time on a quiet "
            "machine for a table)",
            file=sys.stderr,
        )
    return {"device": device_name(dev), "frame": [timing.WIDTH, timing.HEIGHT], **timed}


def device_name(dev: torch.device) -> str:
    """The device in words, for reports: the GPU's name, or the CPU model and thread count."""
    if dev.type == "cuda":
        return torch.cuda.get_device_name(dev)
    import platform

    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [
            ln.split(":", 1)[1] for ln in cpuinfo.read_text().splitlines() if "model name" in ln
        ]
        model = names[0].strip() if names else model
    return f"{model}, {torch.get_num_threads()} threads"


def evaluate(
    run: Path,
    ds: Path,
    split: str = "test",
    baselines: list[Method] | None = None,
    same_time: bool = False,
    sheet: int = 4,
    device: str = "cpu",
    views: str = "base",
    checkpoint: str = "best",
) -> dict:
    """The network (`checkpoint`: best, chosen on val, or last) and baselines on a split;
    writes eval-<split>.json and .png in the run. With `same_time`, each baseline first gets
    the ladder setting of the network's run time."""
    net = load_model(run, checkpoint=checkpoint)
    model, layout, cfg = net.model, net.layout, net.cfg
    check_data(layout, ds, run)
    methods = list(baselines or [])
    budgets = None
    if same_time:
        budgets = same_time_budgets(model, layout, methods, ds, split, device)
        methods = [
            Method(m.spec, m.spec.params(**budgets["methods"][m.name]["params"]))
            if m.name in budgets["methods"]
            else m
            for m in methods
        ]
    table, rows = score(ds, split, methods, model, layout, sheet, device, views=views)
    data = jsondata.relative(cfg.data, run)
    table["run"] = {"steps": cfg.steps, "data": data, "checkpoint": net.chosen}
    if budgets:
        table["same_time"] = budgets
    run = Path(run)
    name = eval_name(manifest.read(ds), split)
    atomic_write(run / f"{name}.json", jsondata.dumps(table, indent=2))
    if rows:
        save_png(contact_sheet(rows), run / f"{name}.png")
    return table


def eval_name(meta: manifest.Manifest, split: str) -> str:
    """eval-<split>, or eval-holdout for the test split of a held-out set (render --holdout),
    from the data set's manifest."""
    holdout = meta.config.get("holdout", False)
    return "eval-holdout" if holdout and split == "test" else f"eval-{split}"


def check_data(layout: Layout, ds: Path, run: Path) -> None:
    """Refuse a data set whose effect or stored buffers differ from what the run's network
    reads, naming what is missing."""
    meta = manifest.read(ds)
    if get_effect(meta.effect).layout != layout:
        raise ValueError(
            f"'{run}' holds a network for {', '.join(layout.inputs)} -> {layout.reference}; "
            f"'{ds}' is a {meta.effect} data set"
        )
    missing = [n for n in layout.inputs if n not in meta.attributes]
    if missing:
        raise ValueError(f"'{ds}' lacks the network's inputs {', '.join(missing)}")


def baseline_output(name: str) -> bool:
    """Whether `name` is a file `score_baseline` writes into its folder: <key>.<method>.exr,
    or the <method>-<split>.json table and .png sheet."""
    stem, _, ext = name.rpartition(".")
    if ext == "exr":
        return stem.rpartition(".")[2] in BASELINES
    method, _, split = stem.rpartition("-")
    return ext in ("json", "png") and method in BASELINES and split in SPLITS


def score_baseline(
    ds: Path,
    split: str,
    m: Method,
    out: Path | None = None,
    device: str = "cpu",
    views: str = "base",
) -> dict:
    """One classic shader on a split: the table as `evaluate` writes it; with `out`, its images
    as <key>.<method>.exr and a contact sheet <method>-<split>.png."""
    if out is not None and Path(out).exists() and not Path(out).is_dir():
        raise ValueError(f"--out '{out}' is a file; expected a folder")
    table, rows = score(ds, split, [m], device=device, images_out=out, views=views)
    if out is not None:
        atomic_write(Path(out) / f"{m.name}-{split}.json", jsondata.dumps(table, indent=2))
        save_png(contact_sheet(rows), Path(out) / f"{m.name}-{split}.png")
    return table


def shade(run: Path, attrs_exr: Path, out_exr: Path) -> None:
    """Run a trained Deep Shader on one sample's attribute EXR; write its output EXR."""
    shade_all(run, [(Path(attrs_exr), Path(out_exr))])


def shaded_name(attrs_exr: Path) -> str:
    """The output name of an attribute file in a folder of outputs: <key>.shaded.exr."""
    return f"{Path(attrs_exr).name.removesuffix('.exr').removesuffix('.attrs')}.shaded.exr"


def shade_all(run: Path, pairs: list[tuple[Path, Path]], show_progress: bool = False) -> None:
    """Run a trained Deep Shader, loaded once, on each (attribute EXR, output EXR) pair."""
    net = load_model(run)
    with Bar("shade", len(pairs), "images", 0, show_progress and len(pairs) > 1) as bar:
        for attrs_exr, out_exr in pairs:
            _shade_one(net, attrs_exr, out_exr)
            bar.advance()


def _shade_one(net, attrs_exr: Path, out_exr: Path) -> None:
    model, layout = net.model, net.layout
    try:
        arrays = exr.decode([ATTRIBUTES[n] for n in layout.inputs], Path(attrs_exr).read_bytes())
    except (RuntimeError, OSError, ValueError) as e:
        raise ValueError(f"'{attrs_exr}' is not a readable EXR ({e})") from e
    ref_buffer = REFERENCES[layout.reference]
    h, w = next(iter(arrays.values())).shape[:2]
    # A non-finite input pixel would spread NaN over the whole image through the convolutions:
    # read it as 0, write 0 there, and say how many there were.
    bad = ~np.all([np.isfinite(a).all(-1) for a in arrays.values()], axis=0)
    if bad.any():
        arrays = {n: np.where(np.isfinite(a), a, 0.0).astype(np.float32) for n, a in arrays.items()}
        print(
            f"dsgen: {int(bad.sum())} pixels of '{attrs_exr}' have NaN or Inf inputs; shaded as 0",
            file=sys.stderr,
        )
    placeholder = np.zeros((h, w, ref_buffer.channels), np.float32)
    image = np.where(bad[..., None], 0.0, predict(model, layout, arrays, placeholder))
    Path(out_exr).parent.mkdir(parents=True, exist_ok=True)  # a folder of outputs, once read
    atomic_write(
        Path(out_exr), exr.encode([ref_buffer], {ref_buffer.name: image.astype(np.float32)})
    )


def export_onnx(run: Path, path: Path) -> Path:
    """The network as ONNX for real-time renderers, from the run folder alone: dynamic batch and
    any image size (the padding to multiples of 2^(levels - 1) and the crop back are in the
    graph), input conditioning included, and `metadata_props` naming the input channels in
    order, mono or RGB, and the size rule."""
    try:
        import onnx
    except ImportError:
        raise ValueError(
            "dsgen export needs onnx: pip install 'dsgen-deep-shading[onnx]'"
        ) from None
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"--out '{path}': its folder does not exist")
    net = load_model(run)
    if net.cfg.levels is None:  # a run's config.json is a resolved one
        raise ValueError(f"'{run}': its config.json names no levels")
    m = 2 ** (net.cfg.levels - 1)
    x = torch.zeros(1, net.layout.in_channels, m, m)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # The TorchScript exporter (needs no onnxscript, traces the size-dependent padding)
        # announces its own deprecation on every call.
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            net.model,
            (x,),
            buffer,  # type: ignore[arg-type]  # torch types f as a path; TorchScript takes files
            input_names=["attributes"],
            output_names=["shading"],
            dynamic_axes={
                "attributes": {0: "batch", 2: "height", 3: "width"},
                "shading": {0: "batch", 2: "height", 3: "width"},
            },
            dynamo=False,
        )
    graph = onnx.load_from_string(buffer.getvalue())
    for key, value in onnx_metadata(net).items():
        graph.metadata_props.add(key=key, value=value)
    atomic_write(path, graph.SerializeToString())
    return path


def onnx_metadata(net) -> dict[str, str]:
    """What a renderer needs to feed the exported network, as ONNX metadata_props."""
    layout = net.layout
    info = layout.to_json()
    mono = layout.mono and layout.per_frame > 1
    return {
        "dsgen.effect": net.effect,
        "dsgen.input_channels": ",".join(info["input_channels"]),
        "dsgen.output_channels": ",".join(info["output_channels"]),
        "dsgen.mono": "true" if layout.mono else "false",
        "dsgen.usage": (
            "run once per colour channel c of R, G, B: inputs written <c> take that channel of "
            "their buffer, and the output is channel c"
            if mono
            else "one pass: the output channels are those listed"
        ),
        "dsgen.size": (
            "any height and width: padded inside the graph to multiples of "
            f"{2 ** (net.cfg.levels - 1)} (replicate) and cropped back"
        ),
        "dsgen.inputs_are": "raw buffers in dsgen's units; the conditioning is in the graph",
        "dsgen.steps": str(net.step),
    }
