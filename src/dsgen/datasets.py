"""Whole-data-set tools: augment, verify, stats, merge. Streaming, shard by shard (no renderer)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from dsgen import augment
from dsgen.effects import get_effect
from dsgen.sample import Sample
from dsgen.sample import decode as decode_sample
from dsgen.schema import ATTRIBUTES, REFERENCES
from dsgen.storage import exr, manifest
from dsgen.storage.shards import ShardWriter, read_samples, sha256

SPLITS = ("train", "val", "test")
AUG_SUFFIX = "-aug"


def _progress(total: int, label: str, show: bool) -> tuple[Progress, int]:
    p = Progress(
        TextColumn(f"[bold]{label}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("samples"),
        TimeRemainingColumn(),
        disable=not show,
    )
    return p, p.add_task(label, total=total)


def _layout(meta: dict) -> tuple[list, object]:
    attrs = [ATTRIBUTES[n] for n in meta["attributes"]]
    (ref,) = [REFERENCES[n] for n in meta["reference"]]
    return attrs, ref


def base_shards(ds: Path, meta: dict) -> list[str]:
    """Shards of rendered (not augmented) samples, relative to `ds`."""
    return [s["path"] for s in meta["shards"] if not Path(s["path"]).stem.endswith(AUG_SUFFIX)]


def augment_dataset(
    ds: Path,
    out: Path | None = None,
    transforms: tuple[str, ...] = augment.PAPER_SIX,
    allow_env_flips: bool = False,
    show_progress: bool = True,
    executor: str = "local",
    address: str | None = None,
) -> dict:
    """Write every transform of every base sample; in place (new `-aug` shards) or into `out`,
    shard by shard here or as one Ray task per shard (`executor='ray'`).

    Each output shard is written under a temporary name and renamed when complete, so an
    interrupted run resumes where it stopped and ends with the same bytes.
    """
    ds = Path(ds)
    meta = manifest.read(ds)
    for name in transforms:
        augment.matrix(name)
    spec = get_effect(meta["effect"])
    flips = [t for t in transforms if np.linalg.det(augment.matrix(t)) < 0]
    if flips and spec.bakes_environment and not allow_env_flips:
        raise ValueError(
            f"effect {spec.name!r} bakes a fixed environment map: flips ({', '.join(flips)}) "
            "would mirror the scene but not the map; pass --allow-env-flips to flip anyway"
        )
    in_place = out is None or Path(out).resolve() == ds.resolve()
    out = ds if in_place else Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out '{out}' is a file; expected a folder")
    done = meta.get("augmentation")
    if in_place and done and done["transforms"] != list(transforms):
        raise ValueError(f"'{ds}' is already augmented with {done['transforms']}")
    if executor not in ("local", "ray"):
        raise ValueError(f"unknown executor {executor!r}; known: local, ray")
    todo = [t for t in transforms if not (in_place and t == "id")]
    shards = base_shards(ds, meta)
    counts = {s["path"]: s["samples"] for s in meta["shards"]}
    jobs = [(rel, out / (rel[:-4] + AUG_SUFFIX + ".tar" if in_place else rel)) for rel in shards]
    jobs = [(rel, target) for rel, target in jobs if not target.exists()]
    total = sum(counts[s] for s in shards) * len(todo)
    progress, bar = _progress(total, "augment", show_progress)
    with progress:
        progress.update(bar, completed=total - sum(counts[rel] for rel, _ in jobs) * len(todo))
        if executor == "ray":
            import ray

            if not ray.is_initialized():
                ray.init(address=address, log_to_driver=False)
            remote = ray.remote(num_cpus=1, max_retries=3, retry_exceptions=True)(augment_shard)
            refs = [remote.remote(str(ds / rel), str(target), todo, meta) for rel, target in jobs]
            while refs:
                done, refs = ray.wait(refs, num_returns=1)
                progress.advance(bar, ray.get(done[0]))
        else:
            for rel, target in jobs:
                progress.advance(bar, augment_shard(ds / rel, target, todo, meta))
    for stale in out.glob("*/*.tmp"):  # left by an interrupted run; every shard is done now
        stale.unlink()
    if not in_place:
        for name in ("render.json",):
            if (ds / name).exists():
                shutil.copy2(ds / name, out / name)
    meta["augmentation"] = {
        "transforms": list(transforms),
        "allow_env_flips": allow_env_flips,
        "source": str(ds.resolve()),
    }
    return manifest.refresh(out, meta)


def augment_shard(source: Path, target: Path, transforms: list[str], meta: dict) -> int:
    """Write `target`: every transform of every sample of shard `source`; samples written."""
    attrs, ref = _layout(meta)
    written = 0
    with ShardWriter(Path(target)) as writer:
        for key, members in read_samples(Path(source)):
            arrays, reference, info = decode_sample(members)
            for name in transforms:
                a, m = augment.transform({**arrays, ref.name: reference}, info, name)
                m["source"] = key
                new_key = key if name == "id" else f"{key}-{name}"
                sample = Sample(new_key, {b.name: a[b.name] for b in attrs}, a[ref.name], m)
                writer.write(new_key, sample.members(attrs, ref))
                written += 1
    return written


def verify(ds: Path, show_progress: bool = True) -> list[str]:
    """Every problem found, one line each (empty: the data set is sound)."""
    ds = Path(ds)
    meta = manifest.read(ds)
    problems = []
    listed = set()
    for entry in meta["shards"]:
        path = ds / entry["path"]
        listed.add(entry["path"])
        if not path.exists():
            problems.append(f"{entry['path']}: missing shard")
        elif sha256(path) != entry["sha256"]:
            problems.append(f"{entry['path']}: sha256 differs from dataset.json (damaged)")
    for split in SPLITS:
        for path in sorted((ds / split).glob("*.tar")):
            if f"{split}/{path.name}" not in listed:
                problems.append(f"{split}/{path.name}: shard not in dataset.json")
    attrs, ref = _layout(meta)
    expected = sorted(c for b in attrs for c in b.exr_channels)
    splits_of: dict[str, set[str]] = {}
    progress, bar = _progress(sum(meta["samples"].values()), "verify", show_progress)
    with progress:
        for split, key, members in iter_samples(ds, meta, problems):
            progress.advance(bar)
            try:
                if sorted(exr.channel_list(members["attrs.exr"])) != expected:
                    problems.append(f"{key}: attribute channels differ from dataset.json")
                    continue
                arrays, reference, info = decode_sample(members)
            except Exception as e:  # any decoding failure is damage to report, not to raise
                problems.append(f"{key}: cannot decode ({e})")
                continue
            problems += [f"{key}: {p}" for p in check_sample(arrays, reference, ref.name)]
            splits_of.setdefault(info.get("source", key), set()).add(split)
    for base, splits in sorted(splits_of.items()):
        if len(splits) > 1:
            problems.append(f"{base}: base image in several splits ({', '.join(sorted(splits))})")
    return problems


def iter_samples(ds: Path, meta: dict, problems: list[str] | None = None):
    """(split, key, members) of every sample; with `problems`, unreadable shards are reported
    there and skipped instead of raising."""
    for entry in meta["shards"]:
        path = ds / entry["path"]
        if not path.exists():
            continue
        try:
            for key, members in read_samples(path):
                yield entry["path"].split("/")[0], key, members
        except Exception as e:  # a damaged tar: report it and go on with the next shard
            if problems is None:
                raise
            problems.append(f"{entry['path']}: cannot read shard ({e})")


def check_sample(arrays: dict[str, np.ndarray], reference: np.ndarray, ref_name: str) -> list[str]:
    """Value problems of one decoded sample."""
    out = []
    mask = arrays["mask"][..., 0] > 0 if "mask" in arrays else None
    for name, a in {**arrays, ref_name: reference}.items():
        if not np.all(np.isfinite(a)):
            out.append(f"{name} has {int((~np.isfinite(a)).sum())} NaN/Inf values")
    if mask is None:
        return out
    if not np.isin(arrays["mask"], (0.0, 1.0)).all():
        out.append("mask holds values other than 0 and 1")
    if "Ds" in arrays and np.any(arrays["Ds"][mask] <= 0):
        out.append("Ds <= 0 on surface pixels")
    for name in ("Ns", "Nw", "Cw"):
        if name in arrays and mask.any():
            length = np.linalg.norm(arrays[name][mask], axis=-1)
            if np.any(np.abs(length - 1) > 1e-2):
                out.append(
                    f"{name} not unit length (|{name}| in [{length.min():.3f}, {length.max():.3f}])"
                )
    if ref_name == "AO" and (reference.min() < 0 or reference.max() > 1):
        out.append(f"AO out of [0, 1]: [{reference.min():.3f}, {reference.max():.3f}]")
    elif reference.min() < 0:
        out.append(f"reference negative: min {reference.min():.3g}")
    return out


def stats(ds: Path, pixels: int = 4096, show_progress: bool = True) -> dict:
    """Per split, per EXR channel: min, mean, max and 1/50/99 % percentiles over surface pixels
    (the reference over all pixels); percentiles from `pixels` random pixels per sample."""
    ds = Path(ds)
    meta = manifest.read(ds)
    attrs, ref = _layout(meta)
    rng = np.random.default_rng(0)
    acc: dict[str, dict[str, dict]] = {}
    progress, bar = _progress(sum(meta["samples"].values()), "stats", show_progress)
    with progress:
        for split, _, members in iter_samples(ds, meta):
            progress.advance(bar)
            arrays, reference, _ = decode_sample(members)
            mask = arrays["mask"][..., 0] > 0
            for b in [*attrs, ref]:
                a = reference if b.name == ref.name else arrays[b.name]
                values = a.reshape(-1, b.channels) if b is ref else a[mask]
                for c, channel in enumerate(b.exr_channels):
                    v = values[:, c]
                    if v.size == 0:
                        continue
                    s = acc.setdefault(split, {}).setdefault(
                        channel, {"min": np.inf, "max": -np.inf, "sum": 0.0, "n": 0, "pick": []}
                    )
                    s["min"], s["max"] = (
                        min(s["min"], float(v.min())),
                        max(s["max"], float(v.max())),
                    )
                    s["sum"] += float(v.sum(dtype=np.float64))
                    s["n"] += v.size
                    s["pick"].append(rng.choice(v, min(pixels, v.size), replace=False))
    out = {}
    for split, channels in acc.items():
        out[split] = {}
        for channel, s in channels.items():
            p1, p50, p99 = np.percentile(np.concatenate(s["pick"]), [1, 50, 99])
            out[split][channel] = {
                "min": s["min"],
                "mean": s["sum"] / s["n"],
                "max": s["max"],
                "p1": float(p1),
                "p50": float(p50),
                "p99": float(p99),
            }
    return out


def merge(inputs: list[Path], out: Path) -> dict:
    """One data set from several of the same effect and layout: shards copied, keys unique."""
    metas = [manifest.read(Path(p)) for p in inputs]
    first = metas[0]
    for p, m in zip(inputs, metas, strict=True):
        for field in ("effect", "attributes", "reference", "resolution"):
            if m[field] != first[field]:
                raise ValueError(
                    f"cannot merge '{p}': its {field} {m[field]!r} differs from "
                    f"'{inputs[0]}' ({first[field]!r})"
                )
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"--out '{out}' exists and is not empty")
    seen: dict[str, str] = {}
    for p, m in zip(inputs, metas, strict=True):
        for entry in m["shards"]:
            with_keys = [k for k, _ in read_samples(Path(p) / entry["path"])]
            for k in with_keys:
                if k in seen:
                    raise ValueError(f"sample key {k!r} is in both '{seen[k]}' and '{p}'")
                seen[k] = str(p)
    for i, (p, m) in enumerate(zip(inputs, metas, strict=True)):
        for entry in m["shards"]:
            split, name = entry["path"].split("/")
            target = out / split / f"{i:02d}-{Path(p).name}-{name}"
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_name(target.name + ".tmp")
            shutil.copyfile(Path(p) / entry["path"], tmp)
            tmp.replace(target)
    merged = dict(first)
    merged["scenes"] = {
        split: sorted({s for m in metas for s in m["scenes"].get(split, [])}) for split in SPLITS
    }
    merged["merged_from"] = [
        {"path": str(Path(p).resolve()), "config": m.get("config"), "seed": m.get("seed")}
        for p, m in zip(inputs, metas, strict=True)
    ]
    return manifest.refresh(out, merged)
