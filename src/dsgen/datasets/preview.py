"""PNG contact sheets of a data set: per sample, every stored attribute beside the reference."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from dsgen import sample as samples
from dsgen.schema import ATTRIBUTES, REFERENCES, SPLITS
from dsgen.storage import manifest
from dsgen.storage.shards import atomic_write, read_samples

TILE = 160
SHEETS = {f"{split}.png" for split in SPLITS}
"""The files `preview` writes into its folder: one contact sheet per split."""
LABEL = 14


def _normalise(a: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Per-channel min-max over the surface pixels: positions and depths."""
    if not m.any():
        return np.zeros_like(a)
    lo, hi = a[m].min(0), a[m].max(0)
    return (a - lo) / np.maximum(hi - lo, 1e-6)


def _log_range(lo: float, hi: float):
    return lambda a, m: (np.log(np.maximum(a, lo)) - np.log(lo)) / (np.log(hi) - np.log(lo))


def _rule(name: str):
    """The picture rule called `name` (a buffer's `display` in the schema): (array, mask) -> RGB."""
    if name.startswith("log:"):
        lo, hi = (float(x) for x in name.split(":")[1:])
        return _log_range(lo, hi)
    return RULES[name]


def _tonemap(a: np.ndarray, m: np.ndarray) -> np.ndarray:
    a = np.maximum(a, 0)
    return (a / (1 + a)) ** (1 / 2.2)


RULES = {
    "as-is": lambda a, m: a,
    "unit-vector": lambda a, m: 0.5 + 0.5 * a,
    "min-max": _normalise,
    "coc": lambda a, m: 0.5 + a / 32,
    "coc-radius": lambda a, m: a / 32,
    "motion": lambda a, m: np.concatenate([a[..., :1] / np.pi, _normalise(a[..., 1:], m)], -1),
    "gamma": lambda a, m: a ** (1 / 2.2),
    "tonemap": _tonemap,
}
"""How a kind of buffer becomes a picture; each buffer names its kind in the schema."""


def to_display(name: str, a: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 picture of buffer `name`, an (H, W, C) array; background dark grey."""
    m = mask[..., 0] > 0
    buffer = ATTRIBUTES.get(name) or REFERENCES.get(name)
    rgb = _rule(buffer.display if buffer else "as-is")(a, m)
    if rgb.shape[-1] == 2:
        rgb = np.concatenate([rgb, np.zeros_like(rgb[..., :1])], -1)
    rgb = np.clip(np.broadcast_to(rgb, a.shape[:2] + (3,)), 0, 1)
    if name != "mask" and name not in REFERENCES:
        rgb = np.where(m[..., None], rgb, 0.15)
    return (rgb * 255 + 0.5).astype(np.uint8)


def _tile(img: np.ndarray, label: str) -> Image.Image:
    tile = Image.new("RGB", (TILE, TILE + LABEL), (30, 30, 30))
    tile.paste(Image.fromarray(img).resize((TILE, TILE), Image.Resampling.NEAREST), (0, LABEL))
    ImageDraw.Draw(tile).text((3, 1), label, fill=(230, 230, 230))
    return tile


def contact_sheet(rows: list[tuple[str, dict[str, np.ndarray]]]) -> Image.Image:
    """One row per (title, {buffer name: (H, W, C) array}), mask needed. A name 'label:buffer'
    shows the array under `label` as `buffer` is shown (a network output as its reference)."""
    cols = max(len(b) for _, b in rows)
    sheet = Image.new("RGB", (cols * TILE, len(rows) * (TILE + LABEL + LABEL)), (20, 20, 20))
    draw = ImageDraw.Draw(sheet)
    for r, (title, buffers) in enumerate(rows):
        y = r * (TILE + 2 * LABEL)
        draw.text((3, y + 1), title, fill=(255, 220, 120))
        for c, (name, a) in enumerate(buffers.items()):
            label, _, kind = name.partition(":")
            picture = to_display(kind or label, a, buffers["mask"])
            sheet.paste(_tile(picture, label), (c * TILE, y + LABEL))
    return sheet


def save_png(image: Image.Image, path: Path) -> None:
    """A PIL image written whole (temporary name, then renamed)."""
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    atomic_write(path, buffer.getvalue())


def preview(dataset: Path, n: int = 8, out: Path | None = None) -> list[Path]:
    """Write one contact sheet per split with up to `n` samples each; the PNG paths."""
    dataset = Path(dataset)
    if n < 1:
        raise ValueError(f"--samples must be >= 1 per split, got {n}")
    meta = manifest.read(dataset)
    manifest.check_shards(dataset, meta)
    out = Path(out) if out else dataset / "preview"
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out '{out}' is a file; expected a folder")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for split in SPLITS:
        rows = []
        for shard in meta.split_shards(split):
            for key, members in read_samples(dataset / shard):
                attrs, ref, info = samples.decode(members, f"{shard}: sample {key!r}")
                rows.append(
                    (f"{key}  ({split}, {info['spp']} spp)", {**attrs, info["reference"]: ref})
                )
                if len(rows) >= n:
                    break
            if len(rows) >= n:
                break
        if rows:
            path = out / f"{split}.png"  # one of SHEETS
            save_png(contact_sheet(rows), path)
            written.append(path)
    return written
