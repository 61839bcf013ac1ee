"""`dataset.json`: what a data set holds, how it was made, and every shard with its checksum."""

from __future__ import annotations

import json
import tarfile
from pathlib import Path

from dsgen.schema import Buffer
from dsgen.storage.shards import sha256

MANIFEST = "dataset.json"


def shard_count(path: Path) -> int:
    """Number of samples in a shard (its json members)."""
    with tarfile.open(path) as tar:
        return sum(1 for name in tar.getnames() if name.endswith(".json"))


def write(
    out: Path,
    *,
    config: dict,
    attributes: list[Buffer],
    reference: Buffer,
    scenes: dict[str, list[str]],
    shards: list[str],
    versions: dict[str, str],
    files: dict[str, dict] | None = None,
) -> dict:
    """Write the manifest for the complete shards among `shards` (paths relative to `out`)."""
    entries, missing = [], []
    for rel in shards:
        path = out / rel
        if path.exists():
            entries.append({"path": rel, "samples": shard_count(path), "sha256": sha256(path)})
        else:
            missing.append(rel)
    manifest = {
        "effect": config["effect"],
        "resolution": [config["res"], config["res"]],
        "spp": {
            "train": config["spp"],
            "val": config.get("val_spp", config["spp"]),
            "test": config["test_spp"],
        },
        "seed": config["seed"],
        "attributes": {b.name: b.exr_channels for b in attributes},
        "attribute_frames": {b.name: b.frame for b in attributes},
        "reference": {reference.name: reference.exr_channels},
        "scenes": scenes,
        "versions": versions,
        "files": files or {},
        "config": config,
        "complete": not missing,
        "missing_shards": missing,
        "samples": {
            split: sum(e["samples"] for e in entries if e["path"].startswith(split + "/"))
            for split in ("train", "val", "test")
        },
        "shards": entries,
    }
    tmp = out / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2))
    tmp.replace(out / MANIFEST)
    return manifest


def read(out: Path) -> dict:
    """The manifest of a data set folder; a clear error if there is none."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise ValueError(f"'{out}' is not a dsgen data set (no {MANIFEST})")
    return json.loads(path.read_text())


def refresh(out: Path, meta: dict) -> dict:
    """Rewrite `meta` for folder `out`: shards as found on disk, with counts and checksums."""
    entries = []
    for split in ("train", "val", "test"):
        for path in sorted((out / split).glob("*.tar")):
            rel = f"{split}/{path.name}"
            entries.append({"path": rel, "samples": shard_count(path), "sha256": sha256(path)})
    meta = dict(meta)
    meta["shards"] = entries
    meta["missing_shards"] = []
    meta["complete"] = True
    meta["samples"] = {
        split: sum(e["samples"] for e in entries if e["path"].startswith(split + "/"))
        for split in ("train", "val", "test")
    }
    tmp = out / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2))
    tmp.replace(out / MANIFEST)
    return meta
