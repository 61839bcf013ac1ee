"""`dataset.json`: what a data set holds, how it was made, and every shard with its checksum."""

from __future__ import annotations

import json
import re
from pathlib import Path

from dsgen.schema import ATTRIBUTES, REFERENCES, SPLITS, Buffer
from dsgen.storage import jsondata
from dsgen.storage.shards import DamagedShard, atomic_write, count_samples, read_samples, sha256

MANIFEST = "dataset.json"
FORMAT = 2
"""The on-disk format: 2 names EXR channels so every reader sees them right (references R, G, B
or Y; motion F.dir, F.len; B.coc) and gives every sample json the same keys; 1 (no `format` key)
is what dsgen wrote before, which `dsgen upgrade` converts."""
REQUIRED = ("effect", "resolution", "spp", "attributes", "reference", "samples", "shards")
SHARD_PATH = re.compile(rf"({'|'.join(SPLITS)})/[^/\\]+\.tar")
"""The only shard paths a manifest may list: inside the data set, one split folder deep."""


def per_split(entries: list[dict]) -> dict[str, int]:
    """Samples per split of a manifest's shard entries."""
    return {s: sum(e["samples"] for e in entries if e["path"].startswith(s + "/")) for s in SPLITS}


def save(out: Path, manifest: dict) -> None:
    """Write `manifest` as the dataset.json of `out`, and its dataset card, atomically."""
    atomic_write(out / CARD, card(manifest))
    atomic_write(out / MANIFEST, jsondata.dumps(manifest, indent=2))


CARD = "README.md"
"""The data set's card: what it holds, and the split of each shard folder for Hugging Face
`datasets.load_dataset(folder)` (which would otherwise also match timing/<split>/*.json)."""
HF_SPLITS = {"train": "train", "val": "validation", "test": "test"}


def card(manifest: dict) -> str:
    """The dataset card of a manifest: YAML `configs` naming each split's shards, then a few
    lines for people."""
    present = [s for s in SPLITS if manifest.get("samples", {}).get(s)]
    files = "".join(f'  - split: {HF_SPLITS[s]}\n    path: "{s}/*.tar"\n' for s in present)
    counts = ", ".join(f"{s} {manifest['samples'][s]}" for s in present) or "none"
    spp = manifest.get("spp", {})
    return (
        f"---\nconfigs:\n- config_name: default\n  data_files:\n{files}---\n\n"
        f"# dsgen data set: {manifest.get('effect')}\n\n"
        f"Samples: {counts}. Resolution {manifest.get('resolution')}, reference spp "
        f"{', '.join(f'{k} {v}' for k, v in spp.items())}, sampler "
        f"{manifest.get('sampler', 'independent')}.\n\n"
        f"Attributes {', '.join(manifest.get('attributes', {}))}; reference "
        f"{', '.join(manifest.get('reference', {}))}. Each shard is a WebDataset tar: "
        "`<key>.attrs.exr`, `<key>.ref.exr`, `<key>.json`. `dataset.json` is the manifest "
        "(checksums, configs, versions); this card is written from it.\n"
    )


def write(
    out: Path,
    *,
    config: dict,
    attributes: list[Buffer],
    reference: Buffer,
    scenes: dict[str, list[str]],
    shards: dict[str, int],
    versions: dict[str, str],
    files: dict[str, dict] | None = None,
    noise: dict[str, float] | None = None,
    recorded: dict[str, str] | None = None,
) -> dict:
    """Write the manifest for the complete shards among `shards` (paths relative to `out`, with
    the samples each must hold); a shard with another count is damaged and refused. `noise`:
    each split's relative noise (`relative_noise`), where references store their errors.
    `recorded`: the sha256 an earlier manifest of `out` gave each shard; a shard that differs
    from it is damaged and refused, never re-hashed into looking healthy."""
    entries, missing = [], []
    for rel, count in shards.items():
        path = out / rel
        if path.exists():
            found = count_samples(path)
            if found != count:
                raise DamagedShard(
                    f"shard '{path}' holds {found} samples, expected {count}: "
                    "damaged; delete it and render again"
                )
            digest = sha256(path)
            if recorded is not None and rel in recorded and recorded[rel] != digest:
                raise DamagedShard(
                    f"shard '{path}' differs from the sha256 {MANIFEST} recorded: damaged; "
                    "delete it and render again (nothing was rewritten)"
                )
            entries.append({"path": rel, "samples": count, "sha256": digest})
        else:
            missing.append(rel)
    manifest = {
        "format": FORMAT,
        "effect": config["effect"],
        "resolution": config.get("resolution") or [config["res"], config["res"]],
        "spp": {
            "train": config["spp"],
            "val": config.get("val_spp", config["spp"]),
            "test": config["test_spp"],
        },
        "seed": config["seed"],
        "sampler": config.get("sampler", "independent"),
        "noise": noise,
        "attributes": {b.name: b.exr_channels for b in attributes},
        "attribute_frames": {b.name: b.frame for b in attributes},
        "reference": {reference.name: reference.exr_channels},
        "scenes": scenes,
        "versions": versions,
        "files": files or {},
        "config": config,
        "complete": not missing,
        "missing_shards": missing,
        "samples": per_split(entries),
        "shards": entries,
    }
    save(out, manifest)
    return manifest


def buffers(meta: dict) -> tuple[list[Buffer], Buffer]:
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


def read(out: Path, strict: bool = True, any_format: bool = False) -> dict:
    """The manifest of a data set folder. A missing or unreadable manifest, a missing key, a
    shard path outside the data set or another format than FORMAT (`any_format=True`: any) is
    one clear error; `strict=False` leaves the shard paths to the caller (verify reports them)."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise ValueError(f"'{out}' is not a dsgen data set (no {MANIFEST})")
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"'{path}' is not valid JSON ({e}); run `dsgen verify`") from e
    missing = [k for k in REQUIRED if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise ValueError(f"'{path}' lacks {', '.join(missing)}; expected a dsgen manifest")
    for entry in meta["shards"]:
        if not isinstance(entry, dict) or {"path", "samples", "sha256"} - entry.keys():
            raise ValueError(f"'{path}': shard entry {entry!r} needs path, samples and sha256")
        if strict and not is_shard_path(entry["path"]):
            raise ValueError(f"'{path}': {bad_path(entry['path'])}")
    if not any_format:
        check_format(meta.get("format", 1), out)
    return meta


def check_format(found, out: Path) -> None:
    """Refuse a data set (or render) in another format than this dsgen's, saying what to do."""
    if found == FORMAT:
        return
    if found == 1:
        raise ValueError(
            f"'{out}' is in dsgen's format 1 (EXR channels AO, RGB.R, F.A/F.R); convert it in "
            f"place, losslessly, with: dsgen upgrade {out}"
        )
    raise ValueError(
        f"'{out}' is in format {found!r}; this dsgen reads format {FORMAT}: use a newer dsgen"
    )


def is_shard_path(rel: str) -> bool:
    return isinstance(rel, str) and SHARD_PATH.fullmatch(rel) is not None


def bad_path(rel) -> str:
    return f"shard path {rel!r} leaves the data set; expected train|val|test/<name>.tar"


def check_shards(ds: Path, meta: dict, splits: tuple[str, ...] | None = None) -> None:
    """Every listed shard (of `splits`) exists with the sha256 and sample count dataset.json
    recorded; DamagedShard naming the first that does not. Commands that read a data set call
    this first, so damaged data is refused, never read or re-hashed into looking healthy."""
    for entry in meta["shards"]:
        if splits is not None and entry["path"].split("/")[0] not in splits:
            continue
        path = Path(ds) / entry["path"]
        if not path.is_file():
            raise DamagedShard(f"shard '{path}' in {MANIFEST} is missing; run `dsgen verify`")
        if sha256(path) != entry["sha256"] or count_samples(path) != entry["samples"]:
            raise DamagedShard(
                f"shard '{path}' differs from {MANIFEST} (sha256 or sample count): damaged; "
                "run `dsgen verify`"
            )


def rewrite(out: Path, meta: dict, kept: list[dict], new: list[str]) -> dict:
    """Write `meta` for folder `out` with the shard entries `kept` (checked against their
    manifest) and the shards `new` that this command wrote (hashed now)."""
    entries = [*kept]
    for rel in new:
        path = out / rel
        entries.append({"path": rel, "samples": count_samples(path), "sha256": sha256(path)})
    entries.sort(key=lambda e: (SPLITS.index(e["path"].split("/")[0]), e["path"]))
    meta = dict(meta)
    meta["format"] = FORMAT
    meta["shards"] = entries
    meta["missing_shards"] = []
    meta["complete"] = True
    meta["samples"] = per_split(entries)
    save(out, meta)
    return meta


def relative_noise(out: Path, shards: list[str]) -> dict[str, float]:
    """Per split, the references' RMS standard error over their RMS value on surface pixels,
    from the `reference_noise` each sample json of `shards` records (`--noise`)."""
    sums: dict[str, list[float]] = {}
    for rel in shards:
        for _, members in read_samples(out / rel):
            noise = json.loads(members["json"])["reference_noise"]
            acc = sums.setdefault(rel.split("/")[0], [0.0, 0.0])
            acc[0] += noise["mean_stderr2"] * noise["pixels"]
            acc[1] += noise["mean_reference2"] * noise["pixels"]
    return {split: (e / r) ** 0.5 if r > 0 else 0.0 for split, (e, r) in sums.items()}
