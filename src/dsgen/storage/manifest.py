"""`dataset.json`: what a data set holds, how it was made, and every shard with its checksum."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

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


@dataclass(frozen=True)
class Shard:
    """One shard a manifest lists: its path inside the data set, samples and sha256."""

    path: str
    samples: int
    sha256: str

    @property
    def split(self) -> str:
        return self.path.split("/")[0]

    def to_json(self) -> dict[str, Any]:
        return {"path": self.path, "samples": self.samples, "sha256": self.sha256}


@dataclass(frozen=True)
class Augmentation:
    """The dihedral transforms `dsgen augment` wrote, and the data set it read."""

    transforms: tuple[str, ...]
    allow_env_flips: bool = False
    source: str | None = None
    """The augmented data set, relative to this one (None: in place, before it was recorded)."""

    def to_json(self) -> dict[str, Any]:
        out = {"transforms": list(self.transforms), "allow_env_flips": self.allow_env_flips}
        return out if self.source is None else {**out, "source": self.source}


@dataclass(frozen=True)
class Manifest:
    """A data set's `dataset.json`, validated once on read: every reader goes through it.
    Keys this dsgen does not know (an older or newer writer's) are kept in `extra`, written back
    as they were."""

    effect: str
    resolution: tuple[int, int]
    """(width, height) of every sample, before rotations."""
    spp: dict[str, int]
    """Reference samples per pixel of each split."""
    attributes: dict[str, tuple[str, ...]]
    """Stored attribute buffers and their EXR channels."""
    reference: dict[str, tuple[str, ...]]
    """The one reference buffer and its EXR channels."""
    shards: tuple[Shard, ...]
    format: int = FORMAT
    seed: int | None = None
    sampler: str = "independent"
    noise: dict[str, float] | None = None
    """Each split's relative reference noise, where references store their errors."""
    attribute_frames: dict[str, str] = field(default_factory=dict)
    scenes: dict[str, list[str]] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)
    files: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    """The resolved command config that wrote the data set (render's or ingest's)."""
    complete: bool = True
    missing_shards: tuple[str, ...] = ()
    augmentation: Augmentation | None = None
    merged_from: tuple[dict[str, Any], ...] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def samples(self) -> dict[str, int]:
        """Samples per split."""
        return per_split(self.shards)

    @property
    def reference_name(self) -> str:
        return next(iter(self.reference))

    @property
    def params(self) -> dict[str, Any] | None:
        """The effect parameters the samples were rendered with (None: not recorded)."""
        return self.config.get("params")

    def split_shards(self, split: str) -> list[str]:
        """The paths of `split`'s shards."""
        return [e.path for e in self.shards if e.split == split]

    def buffers(self) -> tuple[list[Buffer], Buffer]:
        """The stored buffers and the reference, from the schema (checked on read)."""
        return [ATTRIBUTES[n] for n in self.attributes], REFERENCES[self.reference_name]

    def with_shards(self, shards: list[Shard] | tuple[Shard, ...], **changes: Any) -> Manifest:
        """This manifest listing `shards` (sorted by split and path), complete, in FORMAT."""
        ordered = sorted(shards, key=lambda e: (SPLITS.index(e.split), e.path))
        return replace(self, shards=tuple(ordered), format=FORMAT, complete=True,
                       missing_shards=(), **changes)  # fmt: skip

    def to_json(self) -> dict[str, Any]:
        """The dataset.json object, keys in the order dsgen has always written them."""
        out: dict[str, Any] = {
            "format": self.format,
            "effect": self.effect,
            "resolution": list(self.resolution),
            "spp": self.spp,
            "seed": self.seed,
            "sampler": self.sampler,
            "noise": self.noise,
            "attributes": {k: list(v) for k, v in self.attributes.items()},
            "attribute_frames": self.attribute_frames,
            "reference": {k: list(v) for k, v in self.reference.items()},
            "scenes": self.scenes,
            "versions": self.versions,
            "files": self.files,
            "config": self.config,
            "complete": self.complete,
            "missing_shards": list(self.missing_shards),
            "samples": self.samples,
            "shards": [e.to_json() for e in self.shards],
        }
        if self.augmentation is not None:
            out["augmentation"] = self.augmentation.to_json()
        if self.merged_from is not None:
            out["merged_from"] = list(self.merged_from)
        return {**out, **self.extra}

    @classmethod
    def from_json(cls, data: Any, where: str, strict: bool = True) -> Manifest:
        """Validate a parsed dataset.json: one error naming the first bad key and what was
        expected. `strict=False` leaves the shard paths to the caller (verify reports them)."""
        if not isinstance(data, dict):
            raise ValueError(f"'{where}' holds {type(data).__name__}; expected a dsgen manifest")
        missing = [k for k in REQUIRED if k not in data]
        if missing:
            raise ValueError(f"'{where}' lacks {', '.join(missing)}; expected a dsgen manifest")
        known = {f.name for f in fields(cls)} - {"extra"}
        shards = tuple(_shard(e, where, strict) for e in _typed(data, "shards", list, where))
        aug = data.get("augmentation")
        return cls(
            effect=_typed(data, "effect", str, where),
            resolution=_resolution(data["resolution"], where),
            spp=_counts(_typed(data, "spp", dict, where), "spp", where),
            attributes=_channels(data, "attributes", where),
            reference=_channels(data, "reference", where),
            shards=shards,
            format=data.get("format", 1),
            seed=data.get("seed"),
            sampler=data.get("sampler") or "independent",
            noise=data.get("noise"),
            attribute_frames=data.get("attribute_frames") or {},
            scenes=data.get("scenes") or {},
            versions=data.get("versions") or {},
            files=data.get("files") or {},
            config=data.get("config") or {},
            complete=bool(data.get("complete", True)),
            missing_shards=tuple(data.get("missing_shards") or ()),
            augmentation=None if aug is None else _augmentation(aug, where),
            merged_from=None if data.get("merged_from") is None else tuple(data["merged_from"]),
            extra={k: v for k, v in data.items() if k not in known and k != "samples"},
        )


def _typed(data: dict, key: str, kind: type, where: str) -> Any:
    value = data[key]
    if not isinstance(value, kind):
        raise ValueError(f"'{where}': {key} {value!r} is not a {kind.__name__}")
    return value


def _resolution(value: Any, where: str) -> tuple[int, int]:
    if not (isinstance(value, list) and len(value) == 2 and all(_count(v) for v in value)):
        raise ValueError(f"'{where}': resolution {value!r}; expected [width, height]")
    return value[0], value[1]


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _counts(value: dict, key: str, where: str) -> dict[str, int]:
    bad = {k: v for k, v in value.items() if not _count(v)}
    if bad:
        raise ValueError(f"'{where}': {key} {bad!r}; expected whole numbers per split")
    return value


def _channels(data: dict, key: str, where: str) -> dict[str, tuple[str, ...]]:
    """The buffers `key` names with their EXR channels: every name in the schema, and exactly
    one reference."""
    value = _typed(data, key, dict, where)
    if not all(isinstance(c, list | tuple) for c in value.values()):
        raise ValueError(f"'{where}': {key} {value!r}; expected each buffer's EXR channels")
    if key == "attributes":
        unknown = [n for n in value if n not in ATTRIBUTES]
        if unknown:
            raise ValueError(f"{where} names unknown attributes {unknown}; run `dsgen verify`")
    elif len(value) != 1 or next(iter(value)) not in REFERENCES:
        raise ValueError(
            f"{where} names reference {list(value)}; expected one of {', '.join(REFERENCES)}"
        )
    return {k: tuple(v) for k, v in value.items()}


def _shard(entry: Any, where: str, strict: bool) -> Shard:
    if not isinstance(entry, dict) or {"path", "samples", "sha256"} - entry.keys():
        raise ValueError(f"'{where}': shard entry {entry!r} needs path, samples and sha256")
    if strict and not is_shard_path(entry["path"]):
        raise ValueError(f"'{where}': {bad_path(entry['path'])}")
    if not isinstance(entry["path"], str) or not _count(entry["samples"]):
        raise ValueError(f"'{where}': shard entry {entry!r}; expected a path and a sample count")
    return Shard(entry["path"], entry["samples"], entry["sha256"])


def _augmentation(value: Any, where: str) -> Augmentation:
    if not isinstance(value, dict) or not isinstance(value.get("transforms"), list):
        raise ValueError(f"'{where}': augmentation {value!r}; expected its transforms")
    return Augmentation(
        tuple(value["transforms"]), bool(value.get("allow_env_flips")), value.get("source")
    )


def per_split(entries: tuple[Shard, ...] | list[Shard]) -> dict[str, int]:
    """Samples per split of a manifest's shard entries."""
    return {s: sum(e.samples for e in entries if e.split == s) for s in SPLITS}


def save(out: Path, manifest: Manifest) -> Manifest:
    """Write `manifest` as the dataset.json of `out`, and its dataset card, atomically."""
    atomic_write(out / CARD, card(manifest))
    atomic_write(out / MANIFEST, jsondata.dumps(manifest.to_json(), indent=2))
    return manifest


CARD = "README.md"
"""The data set's card: what it holds, and the split of each shard folder for Hugging Face
`datasets.load_dataset(folder)` (which would otherwise also match timing/<split>/*.json)."""
HF_SPLITS = {"train": "train", "val": "validation", "test": "test"}


def card(manifest: Manifest) -> str:
    """The dataset card of a manifest: YAML `configs` naming each split's shards, then a few
    lines for people."""
    samples = manifest.samples
    present = [s for s in SPLITS if samples.get(s)]
    files = "".join(f'  - split: {HF_SPLITS[s]}\n    path: "{s}/*.tar"\n' for s in present)
    counts = ", ".join(f"{s} {samples[s]}" for s in present) or "none"
    return (
        f"---\nconfigs:\n- config_name: default\n  data_files:\n{files}---\n\n"
        f"# dsgen data set: {manifest.effect}\n\n"
        f"Samples: {counts}. Resolution {list(manifest.resolution)}, reference spp "
        f"{', '.join(f'{k} {v}' for k, v in manifest.spp.items())}, sampler "
        f"{manifest.sampler}.\n\n"
        f"Attributes {', '.join(manifest.attributes)}; reference "
        f"{', '.join(manifest.reference)}. Each shard is a WebDataset tar: "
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
) -> Manifest:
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
            entries.append(Shard(rel, count, digest))
        else:
            missing.append(rel)
    manifest = Manifest(
        effect=config["effect"],
        resolution=tuple(config.get("resolution") or [config["res"], config["res"]]),
        spp={
            "train": config["spp"],
            "val": config.get("val_spp", config["spp"]),
            "test": config["test_spp"],
        },
        seed=config["seed"],
        sampler=config.get("sampler", "independent"),
        noise=noise,
        attributes={b.name: tuple(b.exr_channels) for b in attributes},
        attribute_frames={b.name: b.frame for b in attributes},
        reference={reference.name: tuple(reference.exr_channels)},
        scenes=scenes,
        versions=versions,
        files=files or {},
        config=config,
        complete=not missing,
        missing_shards=tuple(missing),
        shards=tuple(entries),
    )
    return save(out, manifest)


def read(out: Path, strict: bool = True, any_format: bool = False) -> Manifest:
    """The manifest of a data set folder. A missing or unreadable manifest, a missing or
    mistyped key, a shard path outside the data set or another format than FORMAT
    (`any_format=True`: any) is one clear error; `strict=False` leaves the shard paths to the
    caller (verify reports them)."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise ValueError(f"'{out}' is not a dsgen data set (no {MANIFEST})")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"'{path}' is not valid JSON ({e}); run `dsgen verify`") from e
    meta = Manifest.from_json(data, str(path), strict)
    if not any_format:
        check_format(meta.format, Path(out))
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


def check_shards(ds: Path, meta: Manifest, splits: tuple[str, ...] | None = None) -> None:
    """Every listed shard (of `splits`) exists with the sha256 and sample count dataset.json
    recorded; DamagedShard naming the first that does not. Commands that read a data set call
    this first, so damaged data is refused, never read or re-hashed into looking healthy."""
    for entry in meta.shards:
        if splits is not None and entry.split not in splits:
            continue
        path = Path(ds) / entry.path
        if not path.is_file():
            raise DamagedShard(f"shard '{path}' in {MANIFEST} is missing; run `dsgen verify`")
        if sha256(path) != entry.sha256 or count_samples(path) != entry.samples:
            raise DamagedShard(
                f"shard '{path}' differs from {MANIFEST} (sha256 or sample count): damaged; "
                "run `dsgen verify`"
            )


def rewrite(out: Path, meta: Manifest, kept: list[Shard], new: list[str], **changes) -> Manifest:
    """Write `meta` (with `changes`) for folder `out` with the shard entries `kept` (checked
    against their manifest) and the shards `new` that this command wrote (hashed now)."""
    entries = [*kept]
    for rel in new:
        path = out / rel
        entries.append(Shard(rel, count_samples(path), sha256(path)))
    return save(out, meta.with_shards(entries, **changes))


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
