"""Evaluating a Deep Shader on a split (paper Sec. 4.2 "Testing"): SSIM and DSSIM per scene and
overall, an optional trivial baseline, and a picture of input / network / reference."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from dsgen.loader import Layout, ShardDataset
from dsgen.losses import ssim
from dsgen.preview import contact_sheet
from dsgen.train import load_model


def predict(model, layout: Layout, arrays: dict[str, np.ndarray], ref: np.ndarray) -> np.ndarray:
    """The network's (H, W, C) image for one sample (mono: run once per colour channel)."""
    with torch.no_grad():
        outs = [model(x[None])[0] for x, _ in layout.examples(arrays, ref)]
    return torch.cat(outs, 0).permute(1, 2, 0).numpy()


def baseline(layout: Layout, arrays: dict[str, np.ndarray], ref: np.ndarray, mean: float):
    """The input's own shading where the effect has one (L), else a constant image."""
    if "L" in layout.inputs:
        return arrays["L"][..., : ref.shape[-1]]
    return np.full_like(ref, mean)


def image_ssim(a: np.ndarray, b: np.ndarray) -> float:
    """Mean SSIM over 8 x 8 tiles and channels of two (H, W, C) images."""
    t = lambda x: torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))[None]  # noqa: E731
    return float(ssim(t(a), t(b)))


def evaluate(
    run: Path, ds: Path, split: str = "test", with_baseline: bool = False, sheet: int = 4
) -> dict:
    """Per-scene and overall mean SSIM / DSSIM; writes eval-<split>.json and .png in the run."""
    model, layout, _ = load_model(run)
    data = ShardDataset(ds, split, loop=False, shuffle=0)
    mean = 0.0
    if with_baseline and "L" not in layout.inputs:  # the constant baseline needs one more pass
        mean = float(np.mean([ref.mean() for _, _, ref, _ in data.samples()]))
    per_scene: dict[str, list] = {}
    rows = []
    for key, arrays, ref, meta in data.samples():  # streamed: one sample in memory at a time
        pred = predict(model, layout, arrays, ref)
        entry = {"ssim": image_ssim(pred, ref)}
        if with_baseline:
            entry["baseline_ssim"] = image_ssim(baseline(layout, arrays, ref, mean), ref)
        per_scene.setdefault(meta["scene"], []).append(entry)
        if len(rows) < sheet:
            shown = "L" if "L" in arrays else layout.inputs[0]
            rows.append(
                (
                    key,
                    {
                        shown: arrays[shown],
                        "mask": arrays["mask"],
                        f"network:{layout.reference}": pred,
                        layout.reference: ref,
                    },
                )
            )

    def summary(entries):
        out = {"samples": len(entries)}
        for k in entries[0]:
            v = float(np.mean([e[k] for e in entries]))
            out[k] = v
            out[k.replace("ssim", "dssim")] = (1 - v) / 2
        return out

    table = {
        "split": split,
        "scenes": {s: summary(e) for s, e in sorted(per_scene.items())},
        "overall": summary([e for es in per_scene.values() for e in es]),
    }
    run = Path(run)
    (run / f"eval-{split}.json").write_text(json.dumps(table, indent=2))
    if rows:
        contact_sheet(rows).save(run / f"eval-{split}.png")
    return table


def shade(run: Path, attrs_exr: Path, out_exr: Path) -> None:
    """Run a trained Deep Shader on one sample's attribute EXR; write its output EXR."""
    from dsgen.schema import ATTRIBUTES, REFERENCES
    from dsgen.storage import exr

    model, layout, _ = load_model(run)
    arrays = exr.decode([ATTRIBUTES[n] for n in layout.inputs], Path(attrs_exr).read_bytes())
    ref_buffer = REFERENCES[layout.reference]
    h, w = next(iter(arrays.values())).shape[:2]
    placeholder = np.zeros((h, w, ref_buffer.channels), np.float32)
    image = predict(model, layout, arrays, placeholder)
    Path(out_exr).write_bytes(exr.encode([ref_buffer], {ref_buffer.name: image}))


def export_onnx(run: Path, path: Path, height: int = 256, width: int = 256) -> Path:
    """The network as ONNX for real-time renderers: dynamic batch and size, where height and
    width must be multiples of 2^(levels - 1) (the padding for other sizes is not exported)."""
    model, layout, _ = load_model(run)
    x = torch.zeros(1, layout.in_channels, height, width)
    torch.onnx.export(
        model,
        (x,),
        str(path),
        input_names=["attributes"],
        output_names=["shading"],
        dynamic_axes={"attributes": {0: "b", 2: "h", 3: "w"}, "shading": {0: "b", 2: "h", 3: "w"}},
        dynamo=False,
    )
    return Path(path)
