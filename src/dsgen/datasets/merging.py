"""Merging data sets of one effect and channel layout into one, their labels checked alike."""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

from dsgen.schema import SPLITS
from dsgen.storage import manifest
from dsgen.storage.jobs import Runner
from dsgen.storage.jsondata import relative
from dsgen.storage.shards import (
    DamagedShard,
    atomic_write,
    read_samples,
    sha256,
)

MERGE_MARKER = "merge.json"


def labels(meta: manifest.Manifest) -> dict:
    """What a manifest says of all its samples and readers act on: effect, layout, size, spp,
    sampler and effect parameters (a merge refuses inputs that differ in any, rather than
    label samples wrongly: gtao scored radius-3 AO as radius 1)."""
    return {
        "effect": meta.effect,
        "attributes": meta.attributes,
        "reference": meta.reference,
        "resolution": meta.resolution,
        "spp": meta.spp,
        "sampler": meta.sampler,
        "effect parameters": meta.params,
    }


def merge(inputs: list[Path], out: Path, show_progress: bool = True) -> manifest.Manifest:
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
    job = Runner("merge", out, MERGE_MARKER, {"inputs": [relative(p, out) for p in inputs]})
    job.claim()
    for p, m in zip(inputs, metas, strict=True):
        manifest.check_shards(Path(p), m)
    seen: dict[str, str] = {}
    for p, m in zip(inputs, metas, strict=True):
        for entry in m.shards:
            with_keys = [k for k, _ in read_samples(Path(p) / entry.path)]
            for k in with_keys:
                if k in seen:
                    raise ValueError(f"sample key {k!r} is in both '{seen[k]}' and '{p}'")
                seen[k] = str(p)
    job.start()
    kept: list[manifest.Shard] = []
    total = sum(e.samples for m in metas for e in m.shards)

    def how_far() -> str:
        return f"{len(kept)} of {sum(len(m.shards) for m in metas)} shards copied"

    with job.running(total, "samples", 0, show_progress, how_far) as bar:
        for i, (p, m) in enumerate(zip(inputs, metas, strict=True)):
            for entry in m.shards:
                kept.append(copy_shard(Path(p), entry, out, f"{i:02d}-{Path(p).name}"))
                bar.advance(entry.samples)
    scenes = {
        split: sorted({s for m in metas for s in m.scenes.get(split, [])}) for split in SPLITS
    }
    merged_from = tuple(
        {"path": relative(p, out), "config": m.config or None, "seed": m.seed}
        for p, m in zip(inputs, metas, strict=True)
    )
    return job.finish(
        lambda: manifest.rewrite(out, first, kept, [], scenes=scenes, merged_from=merged_from)
    )


def copy_shard(ds: Path, entry: manifest.Shard, out: Path, prefix: str) -> manifest.Shard:
    """Copy shard `entry` of `ds` into `out` as `<split>/<prefix>-<name>` (kept when a resumed
    merge copied it whole already), checked against its sha256 as it is read."""
    split, name = entry.path.split("/")
    rel = f"{split}/{prefix}-{name}"
    target = out / rel
    if not target.exists() or sha256(target) != entry.sha256:
        data = (ds / entry.path).read_bytes()
        if hashlib.sha256(data).hexdigest() != entry.sha256:  # changed since checked
            raise DamagedShard(f"shard '{ds / entry.path}' changed while merging")
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(target, data)
    return replace(entry, path=rel)
