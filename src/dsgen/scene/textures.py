"""The texture pool: procedural textures made deterministically, plus any image folder.

Textures are linear RGB in [0, 1], all resized to one square size so the renderer can stack them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

SIZE = 256
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def _value_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Tileable bilinear value noise in [0, 1], (size, size)."""
    grid = rng.random((cells, cells))
    t = np.arange(size) * cells / size
    i0 = np.floor(t).astype(int)
    f = t - i0
    f = f * f * (3 - 2 * f)
    i1 = (i0 + 1) % cells
    rows = grid[i0][:, i0] * (1 - f)[None, :] + grid[i0][:, i1] * f[None, :]
    rows1 = grid[i1][:, i0] * (1 - f)[None, :] + grid[i1][:, i1] * f[None, :]
    return rows * (1 - f)[:, None] + rows1 * f[:, None]


def _fbm(rng: np.random.Generator, size: int) -> np.ndarray:
    out = sum(_value_noise(rng, size, 4 * 2**k) * 0.5**k for k in range(5))
    assert isinstance(out, np.ndarray)  # a sum of 5 arrays, never sum's start 0
    return (out - out.min()) / (np.ptp(out) + 1e-9)


def _pattern(kind: str, rng: np.random.Generator, size: int) -> np.ndarray:
    """One greyscale tileable pattern in [0, 1], (size, size)."""
    y, x = np.mgrid[0:size, 0:size] / size
    n = int(rng.integers(2, 9))
    if kind == "checker":
        return ((np.floor(x * n) + np.floor(y * n)) % 2).astype(float)
    if kind == "stripes":
        return 0.5 + 0.5 * np.sin(2 * np.pi * n * (x if rng.random() < 0.5 else y))
    if kind == "bricks":
        rows = np.floor(y * n * 2)
        u = (x * n + 0.5 * (rows % 2)) % 1
        v = (y * n * 2) % 1
        return ((u > 0.06) & (v > 0.12)).astype(float) * (0.7 + 0.3 * _fbm(rng, size))
    if kind == "dots":
        u, v = (x * n) % 1 - 0.5, (y * n) % 1 - 0.5
        return (u * u + v * v < rng.uniform(0.05, 0.2)).astype(float)
    if kind == "rings":
        r = np.hypot(x - 0.5, y - 0.5) * n * 4 + 2 * _fbm(rng, size)
        return 0.5 + 0.5 * np.sin(2 * np.pi * r)
    if kind == "marble":
        return 0.5 + 0.5 * np.sin(2 * np.pi * (n * x + 4 * _fbm(rng, size)))
    return _fbm(rng, size)


PATTERNS = ("checker", "stripes", "bricks", "dots", "rings", "marble", "noise")


def procedural_pool(count: int = 28, seed: int = 0, size: int = SIZE) -> np.ndarray:
    """(count, size, size, 3) float32 textures: each pattern kind in random colour pairs."""
    rng = np.random.default_rng([seed, 0x7E47])
    out = np.empty((count, size, size, 3), np.float32)
    for i in range(count):
        g = _pattern(PATTERNS[i % len(PATTERNS)], rng, size)[..., None]
        a, b = rng.uniform(0.05, 1.0, 3), rng.uniform(0.05, 1.0, 3)
        out[i] = a * (1 - g) + b * g
    return out


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def load_folder(folder: Path, size: int = SIZE) -> np.ndarray:
    """(N, size, size, 3) float32 linear textures from every image in `folder`, sorted by name."""
    from PIL import Image

    paths = sorted(p for p in Path(folder).rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise ValueError(f"texture folder '{folder}' holds no images ({', '.join(IMAGE_SUFFIXES)})")
    out = np.empty((len(paths), size, size, 3), np.float32)
    for i, p in enumerate(paths):
        try:
            img = Image.open(p).convert("RGB").resize((size, size), Image.Resampling.BILINEAR)
        except (OSError, ValueError, Image.DecompressionBombError) as e:
            raise ValueError(f"--textures: cannot read image '{p}' ({e})") from e
        out[i] = srgb_to_linear(np.asarray(img, np.float32) / 255.0)
    return out


def pool(folders: Sequence[Path] = (), procedural: int = 28) -> np.ndarray:
    """The texture pool: `procedural` generated textures followed by each folder's images."""
    parts = [procedural_pool(procedural)] if procedural else []
    parts += [load_folder(f) for f in folders]
    if not parts:
        raise ValueError("the texture pool is empty: use procedural textures or a folder")
    return np.concatenate(parts)
