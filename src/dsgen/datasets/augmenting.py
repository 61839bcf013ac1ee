"""Augmenting a whole data set: every base sample's dihedral transforms, shard by shard, in
place or into a new folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dsgen import augment
from dsgen.effects import get_effect
from dsgen.pipeline import executors
from dsgen.sample import Sample, decode_stderr, nonfinite
from dsgen.sample import decode as decode_sample
from dsgen.schema import STDERR
from dsgen.storage import manifest
from dsgen.storage.jobs import Runner
from dsgen.storage.jsondata import relative
from dsgen.storage.shards import (
    DamagedShard,
    ShardWriter,
    atomic_write,
    count_samples,
    read_samples,
)

AUG_SUFFIX = "-aug"


def base_shards(meta: manifest.Manifest) -> list[str]:
    """Shards of rendered (not augmented) samples, relative to the data set."""
    return [s.path for s in meta.shards if not Path(s.path).stem.endswith(AUG_SUFFIX)]


def augment_dataset(
    ds: Path,
    out: Path | None = None,
    transforms: tuple[str, ...] = augment.PAPER_SIX,
    allow_env_flips: bool = False,
    show_progress: bool = True,
    executor: str = "local",
    address: str | None = None,
    allow_capture_transforms: bool = False,
) -> manifest.Manifest:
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
    spec = get_effect(meta.effect)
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
    out = ds if in_place or out is None else Path(out)
    done = meta.augmentation
    if in_place and done and done.transforms != tuple(transforms):
        raise ValueError(f"'{ds}' is already augmented with {list(done.transforms)}")
    if executor not in executors.EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; known: {', '.join(executors.EXECUTORS)}")
    command = {
        "source": relative(ds, out),
        "transforms": list(transforms),
        "allow_env_flips": allow_env_flips,
    }
    job = Runner("augment", out, AUGMENT_MARKER, command)
    if not in_place:
        job.claim()
    manifest.check_shards(ds, meta)
    todo = [t for t in transforms if not (in_place and t == "id")]
    shards = base_shards(meta)
    counts = {s.path: s.samples for s in meta.shards}
    targets = {rel: (rel[:-4] + AUG_SUFFIX + ".tar" if in_place else rel) for rel in shards}
    listed = {e.path for e in meta.shards} if in_place else set()
    for rel, target in targets.items():  # written by an interrupted run: complete, or damaged?
        if target not in listed and (out / target).exists():
            expected, found = counts[rel] * len(todo), count_samples(out / target)
            if found != expected:
                raise DamagedShard(
                    f"shard '{out / target}' holds {found} samples, expected {expected}; "
                    "delete it and rerun"
                )
    jobs = [(rel, out / t) for rel, t in targets.items() if not (out / t).exists()]
    if not in_place:
        job.start()
    total = sum(counts[s] for s in shards) * len(todo)
    finished = total - sum(counts[rel] for rel, _ in jobs) * len(todo)

    def how_far() -> str:
        whole = sum((out / t).exists() for t in targets.values())
        return f"{whole} of {len(targets)} shards written"

    with job.running(total, "samples", finished, show_progress, how_far) as bar:
        if executor == "ray":
            calls = [(ds / rel, path, todo, meta) for rel, path in jobs]
            executors.ray_map(augment_shard, calls, bar.advance, address)
        else:
            for rel, path in jobs:
                bar.advance(augment_shard(ds / rel, path, todo, meta))
    if not in_place and (ds / "render.json").exists():
        atomic_write(out / "render.json", (ds / "render.json").read_bytes())
    augmentation = manifest.Augmentation(tuple(transforms), allow_env_flips, relative(ds, out))
    kept = list(meta.shards) if in_place else []
    new = [t for t in targets.values() if t not in listed]
    return job.finish(lambda: manifest.rewrite(out, meta, kept, new, augmentation=augmentation))


AUGMENT_MARKER = "augment.json"


def augment_shard(
    source: Path, target: Path, transforms: list[str], meta: manifest.Manifest
) -> int:
    """Write `target`: every transform of every sample of shard `source`; samples written."""
    attrs, ref = meta.buffers()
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
