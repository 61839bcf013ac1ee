"""Merging data sets of one effect and channel layout into one, their labels checked alike."""

from __future__ import annotations

import hashlib
from pathlib import Path

from dsgen.datasets.jobs import claim, write_marker
from dsgen.schema import SPLITS
from dsgen.storage import manifest
from dsgen.storage.jsondata import relative
from dsgen.storage.shards import (
    DamagedShard,
    atomic_write,
    read_samples,
    remove_stale,
    sha256,
)

MERGE_MARKER = "merge.json"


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
