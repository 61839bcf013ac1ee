"""Verifying a data set: checksums, channels, NaN/Inf, depths, normals, references and labels
of every sample."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from dsgen.effects import EFFECTS, get_effect
from dsgen.progress import Bar
from dsgen.sample import decode as decode_sample
from dsgen.sample import decode_stderr, nonfinite
from dsgen.schema import ATTRIBUTES, REFERENCES, SPLITS
from dsgen.storage import exr, manifest
from dsgen.storage.shards import (
    DamagedShard,
    count_samples,
    is_stale,
    read_samples,
    sha256,
    temporaries,
)


def verify(ds: Path, show_progress: bool = True) -> list[str]:
    """Every problem found, one line each (empty: the data set is sound)."""
    ds = Path(ds)
    meta = manifest.read(ds, strict=False)
    problems = []
    if meta.effect not in EFFECTS:
        return [f"dataset.json: unknown effect {meta.effect!r}; known: {', '.join(EFFECTS)}"]
    listed, readable = set(), []
    for entry in meta.shards:
        rel = entry.path
        if not manifest.is_shard_path(rel):
            problems.append(f"dataset.json: {manifest.bad_path(rel)} (not read)")
            continue
        path = ds / rel
        listed.add(rel)
        if not path.exists():
            problems.append(f"{rel}: missing shard")
            continue
        if sha256(path) != entry.sha256:
            problems.append(f"{rel}: sha256 differs from dataset.json (damaged)")
        try:
            count = count_samples(path)
        except DamagedShard as e:
            problems.append(f"{rel}: cannot read shard ({e.__cause__})")
            continue
        if count != entry.samples:
            problems.append(f"{rel}: {count} samples, dataset.json says {entry.samples}")
        readable.append(entry)
    for split in SPLITS:
        for path in sorted((ds / split).glob("*.tar")):
            if f"{split}/{path.name}" not in listed:
                problems.append(f"{split}/{path.name}: shard not in dataset.json")
    for tmp in temporaries(ds):
        state = "stale, its writer is gone" if is_stale(tmp) else "a writer may still run"
        problems.append(f"{tmp.relative_to(ds)}: leftover temporary file ({state})")
    attrs, ref = meta.buffers()
    spec = get_effect(meta.effect)
    if spec.reference != ref.name or set(spec.inputs) - {b.name for b in attrs}:
        problems.append(
            f"dataset.json: effect {spec.name!r} reads {', '.join(spec.inputs)} and a "
            f"{spec.reference} reference; the data set stores {', '.join(b.name for b in attrs)} "
            f"and a {ref.name} reference"
        )
    expected = sorted(c for b in attrs for c in b.exr_channels)
    size = meta.resolution[::-1]  # (width, height) -> (H, W); rotations swap them
    splits_of: dict[str, set[str]] = {}
    with Bar("verify", sum(meta.samples.values()), "samples", show=show_progress) as bar:
        for shard, key, members in iter_samples(ds, readable, problems):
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


def check_labels(info: dict, meta: manifest.Manifest, split: str) -> list[str]:
    """Where a sample's json and its manifest disagree on what readers act on: the effect,
    reference, spp of its split, sampler and effect parameters (keys either lacks are skipped:
    captured and older data)."""
    pairs = {
        "effect": (info.get("effect"), meta.effect),
        "reference": (info.get("reference"), meta.reference_name),
        "spp": (info.get("spp"), meta.spp.get(split)),
        "sampler": (info.get("sampler"), meta.sampler),
        "effect_params": (info.get("effect_params"), meta.params),
    }
    return [
        f"its json says {name} {mine!r}, dataset.json {theirs!r}"
        for name, (mine, theirs) in pairs.items()
        if mine is not None and theirs is not None and mine != theirs
    ]


def iter_samples(
    ds: Path, shards: Iterable[manifest.Shard], problems: list[str] | None = None
) -> Iterator[tuple[str, str, dict[str, bytes]]]:
    """(shard path, key, members) of every sample of `shards`; with `problems`, unreadable
    shards are reported there and skipped instead of raising."""
    for entry in shards:
        path = ds / entry.path
        if not path.exists():
            continue
        try:
            for key, members in read_samples(path):
                yield entry.path, key, members
        except Exception as e:  # a damaged tar: report it and go on with the next shard
            if problems is None:
                raise
            problems.append(f"{entry.path}: cannot read shard ({e})")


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
