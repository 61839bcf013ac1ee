"""`dsgen upgrade`: converts a format-1 data set to this dsgen's format in place, losslessly.

Format 1 named the references' EXR channels `AO` and `RGB.R/G/B`, motion `F.A`/`F.R` and the
CoC `B`, and gave base samples fewer json keys than augmented ones. Every shard is checked
against dataset.json first; each converted shard's checksum is recorded in `upgrade.json` before
it replaces the old one, so an interrupted upgrade resumes and damaged data is refused.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import replace
from pathlib import Path

from dsgen.sample import IDENTITY, Sample
from dsgen.scene.recipe import provenance
from dsgen.schema import ATTRIBUTES, REFERENCES, Buffer
from dsgen.storage import exr, manifest
from dsgen.storage.jobs import Runner
from dsgen.storage.shards import (
    DamagedShard,
    ShardWriter,
    atomic_write,
    read_samples,
    sha256,
)

MARKER = "upgrade.json"

FORMAT_1 = {
    "F": dataclasses.replace(ATTRIBUTES["F"], suffixes=("A", "R")),
    "B": dataclasses.replace(ATTRIBUTES["B"], suffixes=("",)),
    "AO": dataclasses.replace(REFERENCES["AO"], suffixes=("",), layer=True),
    "RGB": dataclasses.replace(REFERENCES["RGB"], layer=True),
}
"""The buffers whose EXR channels format 1 named differently, as format 1 named them."""


def _v1(b: Buffer) -> Buffer:
    return FORMAT_1.get(b.name, b)


def convert_sample(key: str, members: dict[str, bytes], where: str) -> dict[str, bytes]:
    """A format-1 sample's members in this format: the same values under the new channel
    names (half floats copied exactly), the json with the keys every sample now has."""
    try:
        meta = json.loads(members["json"])
        attrs = [ATTRIBUTES[n] for n in meta["attributes"]]
        ref = REFERENCES[meta["reference"]]
        arrays = exr.decode([_v1(b) for b in attrs], members["attrs.exr"])
        reference = exr.decode([_v1(ref)], members["ref.exr"])[ref.name]
    except (KeyError, TypeError, ValueError, RuntimeError, UnicodeDecodeError) as e:
        raise DamagedShard(f"{where}: sample {key!r} is not a format-1 sample ({e})") from e
    meta.setdefault("augmentation", IDENTITY)
    meta.setdefault("source", key)
    if "scene_source" in meta:
        meta["recipe"] = provenance(meta["scene"], Path(meta.pop("scene_source")))
    return Sample(key, arrays, reference, meta).members(attrs, ref)


def upgrade(ds: Path, show_progress: bool = True) -> tuple[int, int]:
    """Convert data set `ds` to manifest.FORMAT in place; (the format it was in, shards this
    call converted). A data set in this format already keeps its shards and manifest; only a
    missing dataset card (README.md, from before cards) is written."""
    ds = Path(ds)
    meta = manifest.read(ds, any_format=True)
    found = meta.format
    marker = ds / MARKER
    if found == manifest.FORMAT:
        marker.unlink(missing_ok=True)  # an upgrade stopped after its last write
        if not (ds / manifest.CARD).exists():
            atomic_write(ds / manifest.CARD, manifest.card(meta))
        return found, 0
    if found != 1:
        manifest.check_format(found, ds)
    done: dict[str, str] = json.loads(marker.read_text()) if marker.exists() else {}
    todo = []
    for entry in meta.shards:  # every shard checked before anything is written
        path = ds / entry.path
        if not path.is_file():
            raise DamagedShard(f"shard '{path}' in dataset.json is missing; nothing upgraded")
        digest = sha256(path)
        if digest == done.get(entry.path):
            continue
        if digest != entry.sha256:
            raise DamagedShard(
                f"shard '{path}' differs from dataset.json (sha256): damaged; nothing upgraded "
                "(run `dsgen verify` with the dsgen that wrote it)"
            )
        todo.append(entry)
    job = Runner("upgrade", ds, MARKER, {})  # in place: its marker records the shards done

    def how_far() -> str:
        return f"{len(done)} of {len(meta.shards)} shards converted; rerun to finish"

    total = sum(e.samples for e in todo)
    with job.running(total, "samples", 0, show_progress, how_far) as bar:
        for entry in todo:
            path = ds / entry.path

            def record(tmp: Path, rel: str = entry.path) -> None:
                done[rel] = sha256(tmp)
                atomic_write(marker, json.dumps(done, indent=1))

            with ShardWriter(path, before_rename=record) as writer:
                for key, members in read_samples(path):
                    writer.write(key, convert_sample(key, members, str(path)))
                    bar.advance()
    names = {**ATTRIBUTES, **REFERENCES}
    upgraded = replace(
        meta,
        format=manifest.FORMAT,
        attributes={n: tuple(names[n].exr_channels) for n in meta.attributes},
        reference={n: tuple(names[n].exr_channels) for n in meta.reference},
        shards=tuple(replace(e, sha256=done[e.path]) for e in meta.shards),
    )
    render = ds / "render.json"
    if render.is_file():
        config = json.loads(render.read_text())
        atomic_write(render, json.dumps({"format": manifest.FORMAT, **config}, indent=2))
    job.finish(lambda: manifest.save(ds, upgraded))
    marker.unlink()
    return found, len(todo)
