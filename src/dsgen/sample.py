"""A sample: stored attributes, reference and provenance json, encoded as shard members."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from dsgen import __version__
from dsgen.schema import REFERENCES, STDERR, Buffer, get_attribute
from dsgen.storage import exr
from dsgen.storage.shards import DamagedShard


def nonfinite(buffers: dict[str, np.ndarray]) -> dict[str, int]:
    """NaN/Inf count of each buffer that has any (a sample with one must not be trained on)."""
    counts = {name: int((~np.isfinite(a)).sum()) for name, a in buffers.items()}
    return {name: n for name, n in counts.items() if n}


def sample_key(scene: str, view: int) -> str:
    """A rendered sample's key: its scene and view index, `<scene>-<view:06d>`."""
    return f"{scene}-{view:06d}"


IDENTITY = {"transform": "id", "world_mirror": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}
"""A base image's `augmentation`: every sample json has the keys an augmented one has."""


def provenance(
    view: dict,
    *,
    key: str,
    split: str,
    spp: int,
    sampler: str,
    noise: int,
    reference_noise: dict | None,
    seed: int,
    effect: str,
    effect_params: dict,
    effect_view: dict,
    recipe: dict,
    buffers: list[Buffer],
    reference: Buffer,
    variant: str,
) -> dict:
    """A rendered sample's json: the view (`View.to_json`: scene, index, camera, light,
    materials, seeds), where it comes from (the recipe by name, path and sha256) and how it was
    rendered; the one place it is built. Base images carry the augmented samples' keys too
    (`augmentation` the identity, `source` their own key), so every sample has the same keys."""
    return {
        **view,
        "recipe": recipe,
        "augmentation": IDENTITY,
        "source": key,
        "split": split,
        "seed": seed,
        "effect": effect,
        "effect_params": effect_params,
        "effect_view": effect_view,
        "spp": spp,
        "sampler": sampler,
        "noise_replicates": noise,
        "reference_noise": reference_noise,
        "attributes": [b.name for b in buffers],
        "reference": reference.name,
        "dsgen": __version__,
        "variant": variant,
    }


@dataclass
class Sample:
    """One rendered view: (H, W, C) float32 arrays per buffer and its json provenance."""

    key: str
    attributes: dict[str, np.ndarray]
    reference: np.ndarray
    meta: dict
    stderr: np.ndarray | None = None
    """The reference pixels' standard errors (`--noise`), stored as ref.exr's `stderr` layer."""

    def members(self, attrs: list[Buffer], ref: Buffer) -> dict[str, bytes]:
        """Shard members: half-float EXRs and the json."""
        refs = {ref.name: self.reference}
        if self.stderr is not None:
            refs[STDERR[ref.name].name] = self.stderr
        buffers = [ref] if self.stderr is None else [ref, STDERR[ref.name]]
        return {
            "attrs.exr": exr.encode(attrs, self.attributes),
            "ref.exr": exr.encode(buffers, refs),
            "json": json.dumps(self.meta, indent=1, sort_keys=True).encode(),
        }


def decode(
    members: dict[str, bytes], where: str = "sample"
) -> tuple[dict[str, np.ndarray], np.ndarray, dict]:
    """(attributes, reference, meta) from shard members, channel layout read from the json;
    members that do not decode raise DamagedShard naming `where` (shard and key)."""
    try:
        meta = json.loads(members["json"])
        attrs = [get_attribute(n) for n in meta["attributes"]]
        ref = REFERENCES[meta["reference"]]
        return (
            exr.decode(attrs, members["attrs.exr"]),
            exr.decode([ref], members["ref.exr"])[ref.name],
            meta,
        )
    except (KeyError, TypeError, ValueError, RuntimeError, UnicodeDecodeError) as e:
        raise DamagedShard(f"{where} cannot be decoded ({e}); run `dsgen verify`") from e


def noise_summary(reference: np.ndarray, stderr: np.ndarray | None, mask: np.ndarray):
    """What a sample json records of its reference's noise (None without `--noise`): surface
    pixels and the mean squared standard error and reference value over them, all channels."""
    if stderr is None:
        return None
    hit = mask[..., 0] > 0
    return {
        "pixels": int(hit.sum()),
        "mean_stderr2": float(np.mean(np.square(stderr[hit], dtype=np.float64)))
        if hit.any()
        else 0.0,
        "mean_reference2": float(np.mean(np.square(reference[hit], dtype=np.float64)))
        if hit.any()
        else 0.0,
    }


def decode_stderr(members: dict[str, bytes], meta: dict) -> np.ndarray | None:
    """The reference's standard errors of a sample rendered with `--noise`, else None."""
    if not meta.get("noise_replicates"):
        return None
    err = STDERR[meta["reference"]]
    return exr.decode([err], members["ref.exr"])[err.name]
