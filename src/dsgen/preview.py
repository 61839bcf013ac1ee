"""PNG contact sheets of a data set: per sample, every stored attribute beside the reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from dsgen import sample as samples
from dsgen.schema import ATTRIBUTES, REFERENCES
from dsgen.storage import manifest
from dsgen.storage.shards import read_samples

TILE = 160
LABEL = 14


def to_display(name: str, a: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 picture of buffer `name` (H, W, C): how a person wants to see it."""
    frame = (ATTRIBUTES.get(name) or REFERENCES[name]).frame
    m = mask[..., 0] > 0
    if name in ("Ns", "Nw", "Cw"):
        rgb = 0.5 + 0.5 * a
    elif name == "Ps" or a.shape[-1] == 1 and frame == "camera":
        lo = a[m].min(0) if m.any() else 0.0
        hi = a[m].max(0) if m.any() else 1.0
        rgb = (a - lo) / np.maximum(hi - lo, 1e-6)
    elif frame == "radiance":
        rgb = (a / (1 + a)) ** (1 / 2.2)
    elif name == "Rgloss":
        rgb = np.log2(np.maximum(a, 1.0)) / 9
    else:
        rgb = a ** (1 / 2.2) if frame == "material" else a
    rgb = np.clip(np.broadcast_to(rgb, a.shape[:2] + (3,)) if rgb.shape[-1] in (1, 3) else rgb, 0, 1)
    if rgb.shape[-1] != 3:
        rgb = np.concatenate([rgb, np.zeros(rgb.shape[:2] + (3 - rgb.shape[-1],))], -1)
    if name not in ("mask",) and name not in REFERENCES:
        rgb = np.where(m[..., None], rgb, 0.15)
    return (rgb * 255 + 0.5).astype(np.uint8)


def _tile(img: np.ndarray, label: str) -> Image.Image:
    tile = Image.new("RGB", (TILE, TILE + LABEL), (30, 30, 30))
    tile.paste(Image.fromarray(img).resize((TILE, TILE), Image.Resampling.NEAREST), (0, LABEL))
    ImageDraw.Draw(tile).text((3, 1), label, fill=(230, 230, 230))
    return tile


def contact_sheet(rows: list[tuple[str, dict[str, np.ndarray]]]) -> Image.Image:
    """One row per (title, {buffer name: (H, W, C) array}), reference last, mask needed."""
    cols = max(len(b) for _, b in rows)
    sheet = Image.new("RGB", (cols * TILE, len(rows) * (TILE + LABEL + LABEL)), (20, 20, 20))
    draw = ImageDraw.Draw(sheet)
    for r, (title, buffers) in enumerate(rows):
        y = r * (TILE + 2 * LABEL)
        draw.text((3, y + 1), title, fill=(255, 220, 120))
        for c, (name, a) in enumerate(buffers.items()):
            sheet.paste(_tile(to_display(name, a, buffers["mask"]), name), (c * TILE, y + LABEL))
    return sheet


def preview(dataset: Path, n: int = 8, out: Path | None = None) -> list[Path]:
    """Write one contact sheet per split with up to `n` samples each; the PNG paths."""
    dataset = Path(dataset)
    meta = manifest.read(dataset)
    out = Path(out) if out else dataset / "preview"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for split in ("train", "val", "test"):
        rows = []
        for shard in (s["path"] for s in meta["shards"] if s["path"].startswith(split + "/")):
            for key, members in read_samples(dataset / shard):
                attrs, ref, info = samples.decode(members)
                rows.append((f"{key}  ({split}, {info['spp']} spp)", {**attrs, info["reference"]: ref}))
                if len(rows) >= n:
                    break
            if len(rows) >= n:
                break
        if rows:
            path = out / f"{split}.png"
            contact_sheet(rows).save(path)
            written.append(path)
    return written
