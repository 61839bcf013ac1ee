"""Whole-data-set tools: augment, verify, stats, merge. Streaming, shard by shard (no renderer)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from dsgen import augment
from dsgen.effects import EFFECTS, get_effect
from dsgen.pipeline import executors
from dsgen.progress import Bar
from dsgen.sample import Sample, decode_stderr, nonfinite
from dsgen.sample import decode as decode_sample
from dsgen.schema import ATTRIBUTES, REFERENCES, SPLITS, STDERR
from dsgen.stopping import Interrupted, Stopped, signal_name
from dsgen.storage import exr, manifest
from dsgen.storage.shards import (
    DamagedShard,
    ShardWriter,
    atomic_write,
    count_samples,
    is_stale,
    read_samples,
    remove_stale,
    sha256,
    temporaries,
)

AUG_SUFFIX = "-aug"


def _layout(meta: dict) -> tuple[list, object]:
    """The stored buffers and the reference a manifest names; one clear error for names that
    are not in the schema."""
    unknown = [n for n in meta["attributes"] if n not in ATTRIBUTES]
    if unknown:
        raise ValueError(f"dataset.json names unknown attributes {unknown}; run `dsgen verify`")
    refs = list(meta["reference"])
    if len(refs) != 1 or refs[0] not in REFERENCES:
        raise ValueError(
            f"dataset.json names reference {refs}; expected one of {', '.join(REFERENCES)}"
        )
    return [ATTRIBUTES[n] for n in meta["attributes"]], REFERENCES[refs[0]]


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
    allow_capture_transforms: bool = False,
) -> dict:
    """Write every transform of every base sample; in place (new `-aug` shards) or into `out`,
    shard by shard here or as one Ray task per shard (`executor='ray'`).

    The source shards are checked against dataset.json first. Each output shard is written under
    a temporary name and renamed when complete, so an interrupted run resumes where it stopped
    and ends with the same bytes; `out` must be new, empty, or an interrupted run of this same
    command (its `augment.json`).
    """
    ds = Path(ds)
    meta = manifest.read(ds)
    for name in transforms:
        augment.matrix(name)
    spec = get_effect(meta["effect"])
    flips = [t for t in transforms if np.linalg.det(augment.matrix(t)) < 0]
    moved = [t for t in transforms if t != "id"]
    if moved and spec.captured and not allow_capture_transforms:
        raise ValueError(
            f"effect {spec.name!r} is captured under light fixed in camera space: rotations and "
            f"flips ({', '.join(moved)}) would move the light relative to the content; pass "
            "--allow-capture-transforms to augment anyway"
        )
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
    if executor not in executors.EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; known: {', '.join(executors.EXECUTORS)}")
    command = {
        "source": relative(ds, out),
        "transforms": list(transforms),
        "allow_env_flips": allow_env_flips,
    }
    if not in_place:
        claim(out, AUGMENT_MARKER, command, "augment")
    manifest.check_shards(ds, meta)
    todo = [t for t in transforms if not (in_place and t == "id")]
    shards = base_shards(ds, meta)
    counts = {s["path"]: s["samples"] for s in meta["shards"]}
    targets = {rel: (rel[:-4] + AUG_SUFFIX + ".tar" if in_place else rel) for rel in shards}
    listed = {e["path"] for e in meta["shards"]} if in_place else set()
    for rel, target in targets.items():  # written by an interrupted run: complete, or damaged?
        if target not in listed and (out / target).exists():
            expected, found = counts[rel] * len(todo), count_samples(out / target)
            if found != expected:
                raise DamagedShard(
                    f"shard '{out / target}' holds {found} samples, expected {expected}; "
                    "delete it and rerun"
                )
    jobs = [(rel, out / target) for rel, target in targets.items() if not (out / target).exists()]
    if not in_place:
        write_marker(out, AUGMENT_MARKER, command)
    total = sum(counts[s] for s in shards) * len(todo)
    done = total - sum(counts[rel] for rel, _ in jobs) * len(todo)
    try:
        with Bar("augment", total, "samples", done, show_progress) as bar:
            if executor == "ray":
                calls = [(ds / rel, target, todo, meta) for rel, target in jobs]
                executors.ray_map(augment_shard, calls, bar.advance, address)
            else:
                for rel, target in jobs:
                    bar.advance(augment_shard(ds / rel, target, todo, meta))
    except (KeyboardInterrupt, Stopped) as e:
        whole = sum((out / t).exists() for t in targets.values())
        raise Interrupted(signal_name(e), f"{whole} of {len(targets)} shards written") from None
    remove_stale(out)  # left by an interrupted run
    if not in_place and (ds / "render.json").exists():
        atomic_write(out / "render.json", (ds / "render.json").read_bytes())
    meta["augmentation"] = {
        "transforms": list(transforms),
        "allow_env_flips": allow_env_flips,
        "source": relative(ds, out),
    }
    kept = meta["shards"] if in_place else []
    new = [t for t in targets.values() if t not in listed]
    return manifest.rewrite(out, meta, kept, new)


AUGMENT_MARKER = "augment.json"
MERGE_MARKER = "merge.json"


def claim(out: Path, marker: str, command: dict, name: str) -> None:
    """Refuse an output folder that holds anything but an interrupted run of this same command
    (its marker file equal to `command`): another data set is never overwritten."""
    if not out.exists() or not any(out.iterdir()):
        return
    path = out / marker
    if path.is_file() and _resolved(json.loads(path.read_text()), out) == _resolved(command, out):
        return
    if path.is_file():
        raise ValueError(
            f"--out '{out}' holds a different {name} run ({path}); choose another --out"
        )
    raise ValueError(f"--out '{out}' exists and is not empty; expected a new or empty folder")


PATH_KEYS = ("source", "inputs", "src")
"""The keys of a command marker that hold paths, written relative to its folder."""


def relative(path: Path | str, folder: Path) -> str:
    """`path` relative to `folder` (as json files store paths, so that moving both together
    keeps them right)."""
    return Path(os.path.relpath(Path(path).resolve(), Path(folder).resolve())).as_posix()


def _resolved(command: dict, out: Path) -> dict:
    """A marker with its paths absolute (markers before relative paths held absolute ones)."""

    def absolute(p: str) -> str:
        return str((Path(out) / p).resolve())

    return {
        k: ([absolute(p) for p in v] if isinstance(v, list) else absolute(v))
        if k in PATH_KEYS
        else v
        for k, v in command.items()
    }


def write_marker(out: Path, marker: str, command: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if not (out / marker).exists():
        atomic_write(out / marker, json.dumps(command, indent=2))


def augment_shard(source: Path, target: Path, transforms: list[str], meta: dict) -> int:
    """Write `target`: every transform of every sample of shard `source`; samples written."""
    attrs, ref = _layout(meta)
    written = 0
    with ShardWriter(Path(target)) as writer:
        for key, members in read_samples(Path(source)):
            arrays, reference, info = decode_sample(members, f"{source}: sample {key!r}")
            stderr = decode_stderr(members, info)
            if stderr is not None:
                arrays = {**arrays, STDERR[ref.name].name: stderr}
            bad = nonfinite({**arrays, ref.name: reference})
            if bad:
                raise ValueError(
                    f"{source}: sample {key!r} has NaN/Inf values in {', '.join(bad)}; "
                    "refusing to augment it (run `dsgen verify`)"
                )
            for name in transforms:
                a, m = augment.transform({**arrays, ref.name: reference}, info, name)
                m["source"] = key
                new_key = key if name == "id" else f"{key}-{name}"
                error = a.get(STDERR[ref.name].name)
                sample = Sample(new_key, {b.name: a[b.name] for b in attrs}, a[ref.name], m, error)
                writer.write(new_key, sample.members(attrs, ref))
                written += 1
    return written


def verify(ds: Path, show_progress: bool = True) -> list[str]:
    """Every problem found, one line each (empty: the data set is sound)."""
    ds = Path(ds)
    meta = manifest.read(ds, strict=False)
    problems = []
    if meta["effect"] not in EFFECTS:
        return [f"dataset.json: unknown effect {meta['effect']!r}; known: {', '.join(EFFECTS)}"]
    listed, readable = set(), []
    for entry in meta["shards"]:
        rel = entry["path"]
        if not manifest.is_shard_path(rel):
            problems.append(f"dataset.json: {manifest.bad_path(rel)} (not read)")
            continue
        path = ds / rel
        listed.add(rel)
        if not path.exists():
            problems.append(f"{rel}: missing shard")
            continue
        if sha256(path) != entry["sha256"]:
            problems.append(f"{rel}: sha256 differs from dataset.json (damaged)")
        try:
            count = count_samples(path)
        except DamagedShard as e:
            problems.append(f"{rel}: cannot read shard ({e.__cause__})")
            continue
        if count != entry["samples"]:
            problems.append(f"{rel}: {count} samples, dataset.json says {entry['samples']}")
        readable.append(entry)
    for split in SPLITS:
        for path in sorted((ds / split).glob("*.tar")):
            if f"{split}/{path.name}" not in listed:
                problems.append(f"{split}/{path.name}: shard not in dataset.json")
    for tmp in temporaries(ds):
        state = "stale, its writer is gone" if is_stale(tmp) else "a writer may still run"
        problems.append(f"{tmp.relative_to(ds)}: leftover temporary file ({state})")
    attrs, ref = _layout(meta)
    spec = get_effect(meta["effect"])
    if spec.reference != ref.name or set(spec.inputs) - {b.name for b in attrs}:
        problems.append(
            f"dataset.json: effect {spec.name!r} reads {', '.join(spec.inputs)} and a "
            f"{spec.reference} reference; the data set stores {', '.join(b.name for b in attrs)} "
            f"and a {ref.name} reference"
        )
    expected = sorted(c for b in attrs for c in b.exr_channels)
    size = tuple(meta["resolution"])[::-1]  # (width, height) -> (H, W); rotations swap them
    splits_of: dict[str, set[str]] = {}
    with Bar("verify", sum(meta["samples"].values()), "samples", show=show_progress) as bar:
        for shard, key, members in iter_samples(ds, {**meta, "shards": readable}, problems):
            split = shard.split("/")[0]
            bar.advance()
            try:
                if sorted(exr.channel_list(members["attrs.exr"])) != expected:
                    problems.append(f"{key}: attribute channels differ from dataset.json")
                    continue
                arrays, reference, info = decode_sample(members)
                stderr = decode_stderr(members, info)
            except Exception as e:  # any decoding failure is damage to report, not to raise
                problems.append(f"{key}: cannot decode ({e})")
                continue
            shapes = {a.shape[:2] for a in [*arrays.values(), reference]}
            if shapes - {size, size[::-1]}:
                problems.append(
                    f"{key}: images are {sorted(shapes)}, dataset.json says {size} (H, W)"
                )
            problems += [f"{key}: {p}" for p in check_sample(arrays, reference, ref.name)]
            problems += [f"{key}: {p}" for p in check_labels(info, meta, split)]
            if stderr is not None and not (np.isfinite(stderr).all() and stderr.min() >= 0):
                problems.append(f"{key}: stderr is negative or not finite")
            splits_of.setdefault(info.get("source", key), set()).add(split)
    for base, splits in sorted(splits_of.items()):
        if len(splits) > 1:
            problems.append(f"{base}: base image in several splits ({', '.join(sorted(splits))})")
    return problems


def check_labels(info: dict, meta: dict, split: str) -> list[str]:
    """Where a sample's json and its manifest disagree on what readers act on: the effect,
    reference, spp of its split, sampler and effect parameters (keys either lacks are skipped:
    captured and older data)."""
    params, spp = (meta.get("config") or {}).get("params"), meta["spp"]
    pairs = {
        "effect": (info.get("effect"), meta["effect"]),
        "reference": (info.get("reference"), next(iter(meta["reference"]))),
        "spp": (info.get("spp"), spp.get(split) if isinstance(spp, dict) else spp),
        "sampler": (info.get("sampler"), meta.get("sampler")),
        "effect_params": (info.get("effect_params"), params),
    }
    return [
        f"its json says {name} {mine!r}, dataset.json {theirs!r}"
        for name, (mine, theirs) in pairs.items()
        if mine is not None and theirs is not None and mine != theirs
    ]


def iter_samples(ds: Path, meta: dict, problems: list[str] | None = None):
    """(shard path, key, members) of every sample; with `problems`, unreadable shards are
    reported there and skipped instead of raising."""
    for entry in meta["shards"]:
        path = ds / entry["path"]
        if not path.exists():
            continue
        try:
            for key, members in read_samples(path):
                yield entry["path"], key, members
        except Exception as e:  # a damaged tar: report it and go on with the next shard
            if problems is None:
                raise
            problems.append(f"{entry['path']}: cannot read shard ({e})")


def check_sample(arrays: dict[str, np.ndarray], reference: np.ndarray, ref_name: str) -> list[str]:
    """Value problems of one decoded sample: every buffer finite, and what its schema entry's
    `valid` requires."""
    buffers = {**arrays, ref_name: reference}
    out = [f"{name} has {n} NaN/Inf values" for name, n in nonfinite(buffers).items()]
    surface = arrays["mask"][..., 0] > 0 if "mask" in arrays else None
    for name, a in buffers.items():
        rule = (ATTRIBUTES.get(name) or REFERENCES[name]).valid
        if rule == "binary" and not np.isin(a, (0.0, 1.0)).all():
            out.append(f"{name} holds values other than 0 and 1")
        elif rule == "unit-interval" and (a.min() < 0 or a.max() > 1):
            out.append(f"{name} out of [0, 1]: [{a.min():.3f}, {a.max():.3f}]")
        elif rule == "non-negative" and a.min() < 0:
            out.append(f"{name} negative: min {a.min():.3g}")
        elif surface is None or not surface.any():
            continue
        elif rule == "positive" and np.any(a[surface] <= 0):
            out.append(f"{name} <= 0 on surface pixels")
        elif rule == "unit":
            length = np.linalg.norm(a[surface], axis=-1)
            if np.any(np.abs(length - 1) > 1e-2):
                out.append(
                    f"{name} not unit length (|{name}| in [{length.min():.3f}, {length.max():.3f}])"
                )
    return out


class ChannelStats:
    """Running min, mean, max and NaN/Inf count of one EXR channel, and a random pick of its
    values for percentiles."""

    def __init__(self):
        self.min, self.max, self.sum, self.n, self.nonfinite = np.inf, -np.inf, 0.0, 0, 0
        self.picked: list[np.ndarray] = []

    def add(self, values: np.ndarray, every: np.ndarray, pixels: int, rng) -> None:
        """`values`: the channel where it counts (surface pixels); `every`: all its pixels."""
        self.nonfinite += int((~np.isfinite(every)).sum())
        v = values[np.isfinite(values)]
        if v.size == 0:
            return
        self.min, self.max = min(self.min, float(v.min())), max(self.max, float(v.max()))
        self.sum += float(v.sum(dtype=np.float64))
        self.n += v.size
        self.picked.append(rng.choice(v, min(pixels, v.size), replace=False))

    def summary(self) -> dict:
        picked = np.concatenate(self.picked) if self.picked else np.full(1, np.nan)
        p1, p50, p99 = np.percentile(picked, [1, 50, 99])
        nan = float("nan")
        return {
            "min": self.min if self.n else nan,
            "mean": self.sum / self.n if self.n else nan,
            "max": self.max if self.n else nan,
            "p1": float(p1),
            "p50": float(p50),
            "p99": float(p99),
            "nonfinite": self.nonfinite,
        }


def stats(ds: Path, pixels: int = 4096, show_progress: bool = True) -> dict:
    """Per split, per EXR channel: min, mean, max and 1/50/99 % percentiles over the finite
    values of surface pixels (the reference over all pixels), and the count of NaN/Inf values
    over all pixels; percentiles from `pixels` random pixels per sample."""
    ds = Path(ds)
    meta = manifest.read(ds)
    manifest.check_shards(ds, meta)
    attrs, ref = _layout(meta)
    rng = np.random.default_rng(0)
    acc: dict[str, dict[str, ChannelStats]] = {}
    with Bar("stats", sum(meta["samples"].values()), "samples", show=show_progress) as bar:
        for shard, key, members in iter_samples(ds, meta):
            bar.advance()
            arrays, reference, info = decode_sample(members, f"{shard}: sample {key!r}")
            split = acc.setdefault(shard.split("/")[0], {})
            mask = arrays["mask"][..., 0] > 0
            stderr = decode_stderr(members, info)
            if stderr is not None:
                arrays[STDERR[ref.name].name] = stderr
            for b in [*attrs, ref, *([STDERR[ref.name]] if stderr is not None else [])]:
                a = reference if b is ref else arrays[b.name]
                values = a.reshape(-1, b.channels) if b is ref else a[mask]
                for c, channel in enumerate(b.exr_channels):
                    split.setdefault(channel, ChannelStats()).add(
                        values[:, c], a[..., c], pixels, rng
                    )
    return {
        split: {channel: s.summary() for channel, s in channels.items()}
        for split, channels in acc.items()
    }


def labels(meta: dict) -> dict:
    """What a manifest says of all its samples and readers act on: effect, layout, size, spp,
    sampler and effect parameters (a merge refuses inputs that differ in any, rather than
    label samples wrongly: gtao scored radius-3 AO as radius 1)."""
    return {
        "effect": meta["effect"],
        "attributes": meta["attributes"],
        "reference": meta["reference"],
        "resolution": meta["resolution"],
        "spp": meta["spp"],
        "sampler": meta.get("sampler", "independent"),
        "effect parameters": (meta.get("config") or {}).get("params"),
    }


def merge(inputs: list[Path], out: Path) -> dict:
    """One data set from several of the same effect and layout: shards copied, keys unique.
    Every input shard is checked against its manifest first; an interrupted merge into `out`
    resumes (its `merge.json`), anything else in `out` is refused."""
    metas = [manifest.read(Path(p)) for p in inputs]
    first, want = metas[0], labels(metas[0])
    for p, m in zip(inputs, metas, strict=True):
        for field, value in labels(m).items():
            if value != want[field]:
                raise ValueError(
                    f"cannot merge '{p}': its {field} {value!r} differs from "
                    f"'{inputs[0]}' ({want[field]!r}); a merged data set has one "
                    "label of each for all its samples"
                )
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out '{out}' is a file; expected a folder")
    command = {"inputs": [relative(p, out) for p in inputs]}
    claim(out, MERGE_MARKER, command, "merge")
    for p, m in zip(inputs, metas, strict=True):
        manifest.check_shards(Path(p), m)
    seen: dict[str, str] = {}
    for p, m in zip(inputs, metas, strict=True):
        for entry in m["shards"]:
            with_keys = [k for k, _ in read_samples(Path(p) / entry["path"])]
            for k in with_keys:
                if k in seen:
                    raise ValueError(f"sample key {k!r} is in both '{seen[k]}' and '{p}'")
                seen[k] = str(p)
    write_marker(out, MERGE_MARKER, command)
    kept = []
    for i, (p, m) in enumerate(zip(inputs, metas, strict=True)):
        for entry in m["shards"]:
            split, name = entry["path"].split("/")
            rel = f"{split}/{i:02d}-{Path(p).name}-{name}"
            target = out / rel
            if not target.exists() or sha256(target) != entry["sha256"]:
                data = (Path(p) / entry["path"]).read_bytes()
                if hashlib.sha256(data).hexdigest() != entry["sha256"]:  # changed since checked
                    raise DamagedShard(f"shard '{Path(p) / entry['path']}' changed while merging")
                target.parent.mkdir(parents=True, exist_ok=True)
                atomic_write(target, data)
            kept.append({**entry, "path": rel})
    remove_stale(out)
    merged = dict(first)
    merged["scenes"] = {
        split: sorted({s for m in metas for s in m["scenes"].get(split, [])}) for split in SPLITS
    }
    merged["merged_from"] = [
        {"path": relative(p, out), "config": m.get("config"), "seed": m.get("seed")}
        for p, m in zip(inputs, metas, strict=True)
    ]
    return manifest.rewrite(out, merged, kept, [])
