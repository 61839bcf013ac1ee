"""Environment maps: built-in procedural HDR maps and where maps are found (no renderer imports).

Maps are equirectangular (lat-long), (H, W, 3) linear RGB radiance, row 0 looking up (+Y) and
row H-1 down; a direction d maps to u = atan2(d.x, -d.z) / (2 pi) mod 1 and v = acos(d.y) / pi
(Mitsuba's `envmap` convention), pixel centres at ((j + 1/2) / W, (i + 1/2) / H).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import OpenEXR

from dsgen import builtin
from dsgen.storage.shards import atomic_write

SUFFIXES = (".exr", ".hdr")


def builtin_dir() -> Path:
    """The built-in maps: $DSGEN_ENVMAPS, else the installed package's (the repository's
    `textures/env/`)."""
    env = os.environ.get("DSGEN_ENVMAPS")
    return Path(env) if env else builtin.envmaps()


def resolve(name: str) -> Path:
    """A built-in map name (`sky`, `studio`) or a path to an equirectangular .exr / .hdr file."""
    path = Path(name)
    if not path.suffix:
        path = builtin_dir() / f"{name}.exr"
    if path.suffix.lower() not in SUFFIXES or not path.is_file():
        known = ", ".join(sorted(p.stem for p in builtin_dir().glob("*.exr")))
        raise ValueError(
            f"environment map {name!r} not found; expected a .exr or .hdr file or one of: {known}"
        )
    return path


def directions(height: int, width: int) -> np.ndarray:
    """(H, W, 3) unit world directions of the pixel centres."""
    v = (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    theta, phi = np.meshgrid(v * np.pi, u * 2 * np.pi, indexing="ij")
    return np.stack(
        [np.sin(phi) * np.sin(theta), np.cos(theta), -np.cos(phi) * np.sin(theta)], axis=-1
    )


def sky(height: int = 256, sun=(0.45, 0.55, 0.7), sun_radiance: float = 2000.0) -> np.ndarray:
    """A clear sky: blue zenith fading to a bright horizon, a small sun, a grey-brown ground."""
    d = directions(height, 2 * height)
    up = d[..., 1:2]
    zenith, horizon = np.array([0.25, 0.45, 0.9]), np.array([1.0, 1.0, 1.05])
    t = np.clip(up, 0, 1) ** 0.5
    out = np.where(up > 0, horizon * (1 - t) + zenith * t, np.array([0.3, 0.26, 0.22]))
    s = np.asarray(sun, float) / np.linalg.norm(sun)
    cos = d @ s
    out = out + np.where(cos > np.cos(np.radians(1.5)), sun_radiance, 0.0)[..., None]
    out = out + 2.0 * np.exp((cos - 1) / 0.02)[..., None] * np.array([1.0, 0.9, 0.7])  # halo
    return out.astype(np.float32)


def studio(height: int = 256) -> np.ndarray:
    """A dim grey room with three coloured rectangular soft boxes (key, fill, rim)."""
    d = directions(height, 2 * height)
    out = np.full(d.shape, 0.05) + 0.05 * np.clip(d[..., 1:2], 0, 1)
    lights = [  # (direction, half-size in radians, radiance)
        ((1.0, 1.0, 1.0), 0.25, (40.0, 36.0, 30.0)),
        ((-1.0, 0.4, 0.8), 0.35, (4.0, 6.0, 12.0)),
        ((0.0, 0.6, -1.0), 0.15, (30.0, 12.0, 6.0)),
    ]
    for direction, size, radiance in lights:
        c = np.asarray(direction, float) / np.linalg.norm(direction)
        a = np.cross(c, [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(a, c)
        inside = (d @ c > 0) & (np.abs(d @ a) < size) & (np.abs(d @ b) < 0.6 * size)
        out = np.where(inside[..., None], np.asarray(radiance), out)
    return out.astype(np.float32)


BUILTIN = {"sky": sky, "studio": studio}


def write_exr(path: Path, image: np.ndarray) -> None:
    """Save an (H, W, 3) map as a float32 RGB EXR (ZIP), renamed into place whole (render may
    be reading the old one)."""
    channels = {c: np.ascontiguousarray(image[..., i], np.float32) for i, c in enumerate("RGB")}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    data = io.BytesIO()
    OpenEXR.File(header, channels).write(data)
    atomic_write(path, data.getvalue())


def write_builtin(folder: Path) -> list[Path]:
    """Write every built-in map into `folder` as <name>.exr."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in BUILTIN.items():
        write_exr(folder / f"{name}.exr", make())
        paths.append(folder / f"{name}.exr")
    return paths
