"""`dsgen ingest rgbd`: RGB-D captures as data sets of effect rs (Real Shading), and `dsgen
export-rgbd`, the other way, for round trips and for mixing rendered with captured data.

Layouts: a TUM RGB-D sequence (`rgb.txt`, `depth.txt`, 8-bit colour, 16-bit PNG depth in units of
1 / depth_scale metres), or a folder with `rgb/*.png` and `depth/*.png|.exr|.npy` (PNG: units,
EXR and NPY: metres, or disparities with `disparity`) matched by name. SRC is one sequence or a
folder of them. Intrinsics are OpenCV's (pixel centres at integer coordinates), from
--intrinsics or an `intrinsics.json` ({"fx", "fy", "cx", "cy"}) in the sequence or SRC.

Per frame: colour sRGB to linear (the reference); depth in metres (disparity d: f B / (d +
doffs)); Ps by back-projection in dsgen's camera space (OpenCV axes, K with pixel centres at +0.5);
Ds = Ps.z; Ns from the depth by an adaptive plane fit that holds up under quantisation and
sensor noise and never mixes depths across an edge or a crease (`depth_normals`), unit and
facing the camera; mask 0 where depth is missing, out of [min_depth, max_depth], at a
discontinuity (a step of more than `edge` of the depth to both sides, unless both are alike: a
slanted surface), or where no normal can be formed.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from dsgen import __version__
from dsgen.datasets import depth_normals
from dsgen.datasets.ingest_config import IngestConfig, Intrinsics
from dsgen.sample import IDENTITY, Sample, sample_key
from dsgen.scene.textures import srgb_to_linear
from dsgen.schema import ATTRIBUTES, REFERENCES, SPLITS
from dsgen.stopping import Interrupted
from dsgen.storage import manifest
from dsgen.storage.shards import (
    ShardWriter,
    atomic_write,
    owned_tmp,
    read_samples,
    sha256,
)

STORED = [ATTRIBUTES[n] for n in ("Ps", "Ns", "Ds", "mask")]
"""What a captured sample stores beside its photograph."""
MARKER = "ingest.json"
DEPTH_SUFFIXES = (".png", ".exr", ".npy")


@dataclass(frozen=True)
class Frame:
    sequence: str
    index: int
    rgb: Path
    depth: Path


def _is_sequence(folder: Path) -> bool:
    return (folder / "rgb.txt").is_file() or (folder / "rgb").is_dir()


def sequences(src: Path) -> list[Path]:
    """SRC itself if it is a sequence, else its sub-folders that are, sorted."""
    if not src.is_dir():
        raise ValueError(f"'{src}' is not a folder of RGB-D frames")
    if _is_sequence(src):
        return [src]
    found = sorted(p for p in src.iterdir() if p.is_dir() and _is_sequence(p))
    if not found:
        raise ValueError(f"'{src}' holds no RGB-D sequence (rgb.txt, or rgb/ and depth/)")
    return found


def _tum_list(path: Path) -> list[tuple[float, str]]:
    rows = []
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            stamp, name = line.split()[:2]
            rows.append((float(stamp), name))
    return rows


def frames(seq: Path) -> list[Frame]:
    """The frames of one sequence: TUM lists associated by nearest timestamp (within 20 ms),
    or rgb/ and depth/ files matched by name."""
    if (seq / "rgb.txt").is_file():
        rgb, depth = _tum_list(seq / "rgb.txt"), _tum_list(seq / "depth.txt")
        stamps = np.array([t for t, _ in depth])
        out: list[Frame] = []
        for t, name in rgb:
            j = int(np.abs(stamps - t).argmin()) if len(stamps) else -1
            if j >= 0 and abs(stamps[j] - t) <= 0.02:
                out.append(Frame(seq.name, len(out), seq / name, seq / depth[j][1]))
        return out
    files = {p.stem: p for p in sorted((seq / "depth").glob("*")) if p.suffix in DEPTH_SUFFIXES}
    colour = (p for p in sorted((seq / "rgb").glob("*")) if p.suffix.lower() in COLOUR_SUFFIXES)
    names = [p for p in colour if p.stem in files]
    return [Frame(seq.name, i, p, files[p.stem]) for i, p in enumerate(names)]


COLOUR_SUFFIXES = (".png", ".jpg", ".jpeg")
"""Colour frames of an rgb/ folder (8 bits a channel; Redwood and ScanNet write JPEG)."""
TUM_DEPTH_SCALE = 5000.0


def calibration(cfg: IngestConfig, seq: Path) -> tuple[Intrinsics, float]:
    """A sequence's intrinsics and depth scale: the options, else its (or SRC's)
    intrinsics.json, whose optional depth_scale defaults to TUM's 5000."""
    found: dict[str, Any] = {}
    where = ""
    for folder in (seq, Path(cfg.src)):
        if (folder / "intrinsics.json").is_file():
            where = str(folder / "intrinsics.json")
            try:
                found = json.loads((folder / "intrinsics.json").read_text())
            except json.JSONDecodeError as e:
                raise ValueError(f"'{where}' is not valid JSON ({e})") from None
            break
    scale = cfg.depth_scale or number(found, "depth_scale", where, TUM_DEPTH_SCALE)
    if not 0 < scale < np.inf:
        raise ValueError(
            f"'{where}': depth_scale must be finite and > 0 units per metre, got {scale}"
        )
    if cfg.intrinsics:
        return Intrinsics.parse(cfg.intrinsics), scale
    if found:
        fx, fy, cx, cy = (number(found, c, where) for c in ("fx", "fy", "cx", "cy"))
        return Intrinsics.checked(fx, fy, cx, cy, f"'{where}'"), scale
    raise ValueError(
        f"no intrinsics for '{seq}': pass --intrinsics fx,fy,cx,cy or add intrinsics.json"
    )


def number(found: dict, key: str, where: str, default: float | None = None) -> float:
    """found[key] as a float, or one line naming the file and the key."""
    if key not in found:
        if default is not None:
            return default
        raise ValueError(f"'{where}' lacks {key}; expected fx, fy, cx, cy in pixels")
    try:
        return float(found[key])
    except (TypeError, ValueError):
        raise ValueError(f"'{where}': {key} {found[key]!r} is not a number") from None


def read_depth(path: Path, cfg: IngestConfig, k: Intrinsics, scale: float) -> np.ndarray:
    """(H, W) float64 depth in metres, 0 where missing."""
    if path.suffix == ".npy":
        raw = np.load(path).astype(np.float64)
    elif path.suffix == ".exr":
        import OpenEXR

        channels = OpenEXR.File(str(path), separate_channels=True).channels()
        raw = np.asarray(next(iter(channels.values())).pixels, np.float64)
    else:
        with Image.open(path) as image:
            if not cfg.disparity and image.mode not in ("I;16", "I;16B", "I", "F"):
                raise ValueError(
                    f"depth '{path}' is an image of mode {image.mode} (8 bits a channel); "
                    "expected 16-bit PNG depth in 1 / depth_scale metres, or .exr / .npy in metres"
                )
            raw = np.asarray(image, np.float64)
        raw = raw if cfg.disparity else raw / scale
    raw = raw[..., 0] if raw.ndim == 3 else raw
    raw = np.where(np.isfinite(raw), raw, 0.0)
    if cfg.disparity:
        if cfg.stereo_baseline is None:  # IngestConfig.checked refuses this
            raise ValueError("--disparity needs --stereo-baseline, metres, > 0")
        d = raw + cfg.doffs
        return np.where(
            (raw > 0) & (d > 0), k.fx * cfg.stereo_baseline / np.where(d > 0, d, 1.0), 0.0
        )
    return np.maximum(raw, 0.0)


def fitted_size(w: int, h: int, cfg: IngestConfig) -> tuple[int, int]:
    """(width, height) of a w x h frame after --crop and --res; one clear error where they do
    not fit it."""
    if cfg.crop:
        if cfg.crop > min(h, w):
            raise ValueError(f"--crop {cfg.crop} exceeds the {w}x{h} frame")
        w = h = cfg.crop
    if cfg.res and cfg.res != w:
        if h != w:
            raise ValueError(f"--res needs square frames (or --crop), got {w}x{h}")
        w = h = cfg.res
    return w, h


def check_frames(by_split: dict[str, list[Frame]], cfg: IngestConfig, calib: dict) -> None:
    """Every frame's colour fits --crop and --res and all come out one size (read from the
    image headers), and its depth reads (16-bit, or metres) with some pixels in range: all
    before anything is written (an all-zero depth made empty samples that verify passed)."""
    sizes: dict[tuple[int, int], Path] = {}
    for f in (f for fs in by_split.values() for f in fs):
        with Image.open(f.rgb) as image:
            sizes.setdefault(fitted_size(*image.size, cfg), f.rgb)
        depth = read_depth(f.depth, cfg, *calib[f.sequence])
        if not ((depth >= cfg.min_depth) & (depth <= cfg.max_depth)).any():
            raise ValueError(
                f"depth '{f.depth}' has no pixel between --min-depth {cfg.min_depth} and "
                f"--max-depth {cfg.max_depth} m (largest {depth.max():.4g} m); expected a "
                "capture with surface pixels (check --depth-scale)"
            )
    if len(sizes) > 1:
        shown = ", ".join(f"{w}x{h} ({path.name})" for (w, h), path in sizes.items())
        raise ValueError(f"frames come out in different sizes: {shown}; use --crop or --res")


def fit(colour: np.ndarray, depth: np.ndarray, k: Intrinsics, cfg: IngestConfig):
    """Crop and resize colour (area filter) and depth (nearest), with the intrinsics."""
    h, w = depth.shape
    if colour.shape[:2] != (h, w):
        raise ValueError(f"colour {colour.shape[1]}x{colour.shape[0]} and depth {w}x{h} differ")
    fitted_size(w, h, cfg)
    if cfg.crop:
        top, left = (h - cfg.crop) // 2, (w - cfg.crop) // 2
        colour = colour[top : top + cfg.crop, left : left + cfg.crop]
        depth = depth[top : top + cfg.crop, left : left + cfg.crop]
        k = Intrinsics(k.fx, k.fy, k.cx - left, k.cy - top)
        h = w = cfg.crop
    if cfg.res and cfg.res != w:
        s = cfg.res / w
        image = Image.fromarray(np.clip(colour * 255 + 0.5, 0, 255).astype(np.uint8))
        colour = np.asarray(image.resize((cfg.res, cfg.res), Image.Resampling.BOX)) / 255.0
        rows = np.minimum(((np.arange(cfg.res) + 0.5) / s).astype(int), h - 1)
        depth = depth[rows][:, rows]
        k = Intrinsics(k.fx * s, k.fy * s, (k.cx + 0.5) * s - 0.5, (k.cy + 0.5) * s - 0.5)
    return colour, depth, k


def buffers(
    depth: np.ndarray, k: Intrinsics, cfg: IngestConfig, quantum: float = 0.0
) -> dict[str, np.ndarray]:
    """Ps, Ns, Ds and mask of one (H, W) depth image in metres (module docstring); `quantum`:
    its depth step in metres (0: float depth)."""
    h, w = depth.shape
    K = k.K()
    u = (np.arange(w) + 0.5 - K[0, 2]) / K[0, 0]
    v = (np.arange(h) + 0.5 - K[1, 2]) / K[1, 1]
    z = depth
    P = np.stack([u[None, :] * z, v[:, None] * z, z], -1)
    valid = (z >= cfg.min_depth) & (z <= cfg.max_depth)
    n = depth_normals.estimate(
        P, valid, K[0, 0], quantum, cfg.normal_window, cfg.normal_smoothing, cfg.edge
    )
    mask = valid & ~discontinuity(np.where(valid, z, np.nan), cfg.edge) & (np.abs(n).sum(-1) > 0)
    m = mask[..., None]
    return {
        "Ps": np.where(m, P, 0.0).astype(np.float32),
        "Ns": np.where(m, n, 0.0).astype(np.float32),
        "Ds": np.where(m, z[..., None], 0.0).astype(np.float32),
        "mask": m.astype(np.float32),
    }


def discontinuity(z: np.ndarray, edge: float) -> np.ndarray:
    """(H, W) bool: pixels with a depth step of more than `edge` of their depth to both
    neighbours along a row or a column (unless the two steps are alike: a slanted surface),
    or a missing neighbour (NaN) on one side and such a step on the other: a mixed pixel."""
    h, w = z.shape
    zp = np.pad(z, 1, constant_values=np.nan)
    found = np.zeros((h, w), bool)
    for a, b in (((1, 2), (1, 0)), ((2, 1), (0, 1))):
        jf = np.abs(zp[a[0] : a[0] + h, a[1] : a[1] + w] - z)
        jb = np.abs(z - zp[b[0] : b[0] + h, b[1] : b[1] + w])
        jf, jb = np.where(np.isnan(jf), np.inf, jf), np.where(np.isnan(jb), np.inf, jb)
        jump = np.minimum(jf, jb)
        with np.errstate(invalid="ignore"):  # inf - inf where both neighbours are missing
            slope = np.isfinite(jf) & np.isfinite(jb) & (np.abs(jf - jb) <= 0.25 * jump)
        found |= ~((jump <= edge * z) | slope)
    return found


def sample_of(frame: Frame, split: str, cfg: IngestConfig, calib) -> Sample:
    k0, scale = calib
    colour = np.asarray(Image.open(frame.rgb).convert("RGB"), np.float64) / 255.0
    depth = read_depth(frame.depth, cfg, k0, scale)
    colour, depth, k = fit(colour, depth, k0, cfg)
    quantum = 0.0 if cfg.disparity or frame.depth.suffix != ".png" else 1.0 / scale
    arrays = buffers(depth, k, cfg, quantum)
    h, w = depth.shape
    key = sample_key(frame.sequence, frame.index)
    meta = {
        "scene": frame.sequence,
        "view": frame.index,
        "camera": {
            "to_world": np.eye(4).tolist(),
            "fov_deg": float(np.degrees(2 * np.arctan(w / (2 * k.fx)))),
            "width": w,
            "height": h,
            "K": k.K().tolist(),
        },
        "capture": {
            "rgb": {"file": frame.rgb.name, "sha256": sha256(frame.rgb)},
            "depth": {"file": frame.depth.name, "sha256": sha256(frame.depth)},
            "intrinsics": asdict(k0),
            "depth_scale": None if cfg.disparity else scale,
            "disparity": cfg.disparity,
            "baseline": cfg.stereo_baseline,
            "doffs": cfg.doffs,
        },
        "split": split,
        "seed": cfg.seed,
        "effect": "rs",
        "spp": 1,
        "attributes": [b.name for b in STORED],
        "reference": "RGB",
        "augmentation": IDENTITY,
        "source": key,
        "dsgen": __version__,
    }
    reference = srgb_to_linear(colour).astype(np.float32)
    return Sample(key, arrays, reference, meta)


def splits_of(cfg: IngestConfig, seqs: list[Path]) -> dict[str, list[Frame]]:
    """Frames per split: whole sequences (test by name, val the last share of the rest) or
    frames of every sequence (val and test the last shares of each)."""
    out: dict[str, list[Frame]] = {s: [] for s in SPLITS}
    names = [s.name for s in seqs]
    unknown = [t for t in cfg.test if t not in names]
    if unknown:
        raise ValueError(f"--test names unknown sequences {unknown}; found {', '.join(names)}")
    if cfg.split_by == "sequence":
        rest = [s for s in seqs if s.name not in cfg.test]
        n_val = round(len(rest) * cfg.val_fraction)
        for i, s in enumerate(rest):
            out["val" if i >= len(rest) - n_val else "train"] += frames(s)
        for s in seqs:
            if s.name in cfg.test:
                out["test"] += frames(s)
        return out
    for s in seqs:
        fs = frames(s)
        n_test, n_val = round(len(fs) * cfg.test_fraction), round(len(fs) * cfg.val_fraction)
        n_train = len(fs) - n_test - n_val
        out["train"] += fs[:n_train]
        out["val"] += fs[n_train : n_train + n_val]
        out["test"] += fs[n_train + n_val :]
    return out


def ingest(cfg: IngestConfig, out: Path, show_progress: bool = True) -> manifest.Manifest:
    """Write the data set of `cfg` into `out` (resumable: complete shards are kept, a folder
    holding anything else is refused); its manifest."""
    from dsgen.storage.jobs import Runner
    from dsgen.storage.jsondata import relative

    cfg = cfg.checked()
    out = Path(out)
    src = Path(cfg.src)
    seqs = sequences(src)
    intrinsics = {s.name: calibration(cfg, s) for s in seqs}
    by_split = splits_of(cfg, seqs)
    if not any(by_split.values()):
        raise ValueError(f"'{src}' holds no matching colour and depth frames")
    check_frames(by_split, cfg, intrinsics)
    command = json.loads(json.dumps({**asdict(cfg), "src": relative(src, out)}))  # as stored
    job = Runner("ingest", out, MARKER, command)
    job.claim()
    tasks = []
    for split, fs in by_split.items():
        for seq in dict.fromkeys(f.sequence for f in fs):
            mine = [f for f in fs if f.sequence == seq]
            for start in range(0, len(mine), cfg.shard_size):
                tasks.append((split, mine[start : start + cfg.shard_size]))
    shards = {f"{split}/{fs[0].sequence}-{fs[0].index:06d}.tar": (split, fs) for split, fs in tasks}
    job.start()
    todo = {rel: v for rel, v in shards.items() if not (out / rel).exists()}
    total = sum(len(fs) for _, fs in shards.values())
    done = total - sum(len(fs) for _, fs in todo.values())

    def how_far() -> str:
        whole = sum((out / rel).exists() for rel in shards)
        return f"{whole} of {len(shards)} shards written"

    try:
        with job.running(total, "frames", done, show_progress, how_far, f"ingest -> {out}") as bar:
            for rel, (split, fs) in todo.items():
                with ShardWriter(out / rel) as writer:
                    for f in fs:
                        s = sample_of(f, split, cfg, intrinsics[f.sequence])
                        writer.write(s.key, s.members(STORED, REFERENCES["RGB"]))
                        bar.advance()
    except Interrupted:  # stopped: the marker stays, so the same command resumes
        raise
    except Exception:  # a failure before any shard was whole leaves nothing to resume
        if not any((out / rel).exists() for rel in shards):
            (out / MARKER).unlink(missing_ok=True)  # so the corrected command may start
            for folder in sorted(out.rglob("*"), reverse=True):  # the empty split folders
                with contextlib.suppress(OSError):
                    folder.rmdir()  # only if empty
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    _, members = next(read_samples(out / next(iter(shards))))  # the size the frames have
    camera = json.loads(members["json"])["camera"]
    w, h = camera["width"], camera["height"]
    config = {
        "effect": "rs",
        "res": None,
        "resolution": [w, h],
        "spp": 1,
        "val_spp": 1,
        "test_spp": 1,
        "seed": cfg.seed,
        "params": {},
        "ingest": command,
    }
    scenes = {s: sorted({f.sequence for f in fs}) for s, fs in by_split.items() if fs}
    return job.finish(
        lambda: manifest.write(
            out,
            config=config,
            attributes=STORED,
            reference=REFERENCES["RGB"],
            scenes=scenes,
            shards={rel: len(fs) for rel, (_, fs) in shards.items()},
            versions={"dsgen": __version__, "mitsuba": "-", "variant": "captured"},
        )
    )


def export_rgbd(
    ds: Path, out: Path, colour: str = "L", exposure: float = 1.0, depth_scale: float = 1000.0
) -> int:
    """Write a rendered data set as TUM-style captures, one sequence per scene: colour (the
    buffer `colour`, or 'reference') as 8-bit sRGB, Ds as 16-bit PNG in 1 / depth_scale m,
    intrinsics.json; the number of frames written."""
    ds, out = Path(ds), Path(out)
    for name, value in (("--exposure", exposure), ("--depth-scale", depth_scale)):
        if not 0 < value < np.inf:
            raise ValueError(f"{name} must be finite and > 0, got {value}")
    meta = manifest.read(ds)
    manifest.check_shards(ds, meta)
    if colour != "reference" and colour not in meta.attributes:
        raise ValueError(
            f"'{ds}' stores no {colour!r} (render with --attributes all, or --colour reference)"
        )
    if "Ds" not in meta.attributes:
        raise ValueError(f"'{ds}' stores no Ds (render with --attributes all)")
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"--out '{out}' is not empty; expected a new folder")
    final, out = out, owned_tmp(out)  # written whole, then renamed: a failure leaves nothing
    try:
        written = _export(ds, meta, out, colour, exposure, depth_scale)
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    if final.exists():
        final.rmdir()  # empty, checked above
    os.replace(out, final)
    return written


def _export(
    ds: Path, meta: manifest.Manifest, out: Path, colour: str, exposure: float, depth_scale: float
):
    """export_rgbd's writing, into the folder `out`."""
    from dsgen.datasets.checks import iter_samples
    from dsgen.sample import decode

    written = 0
    lists: dict[str, list[str]] = {}
    for shard, key, members in iter_samples(ds, meta.shards):
        arrays, reference, info = decode(members, f"{shard}: sample {key!r}")
        seq = out / info["scene"]
        (seq / "rgb").mkdir(parents=True, exist_ok=True)
        (seq / "depth").mkdir(exist_ok=True)
        c = reference if colour == "reference" else arrays[colour]
        c = np.clip(c[..., :3] * exposure, 0, 1)
        srgb = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
        Image.fromarray((srgb * 255 + 0.5).astype(np.uint8)).save(seq / "rgb" / f"{key}.png")
        units = np.round(arrays["Ds"][..., 0] * depth_scale) * (arrays["mask"][..., 0] > 0)
        if units.max() > 65535:
            raise ValueError(
                f"{key}: depth beyond {65535 / depth_scale:.1f} m; lower --depth-scale"
            )
        Image.fromarray(units.astype(np.uint16)).save(seq / "depth" / f"{key}.png")
        K = np.array(info["camera"]["K"])
        calib = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2] - 0.5, "cy": K[1, 2] - 0.5}
        atomic_write(seq / "intrinsics.json", json.dumps({**calib, "depth_scale": depth_scale}))
        n = len(lists.setdefault(seq.name, []))
        lists[seq.name].append(f"{n / 30:.6f} {key}")
        written += 1
    for name, rows in lists.items():
        for kind in ("rgb", "depth"):
            lines = [f"{r.split()[0]} {kind}/{r.split()[1]}.png" for r in rows]
            atomic_write(
                out / name / f"{kind}.txt", "# timestamp filename\n" + "\n".join(lines) + "\n"
            )
    return written
