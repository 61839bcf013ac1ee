"""Registry of the procedural scene generators (10 for training, 4 held out for testing).

Each generator's `build(rng)` returns one `trimesh.Trimesh` per object (one material each), in
metres with +Y up and the ground at y = 0; all randomness comes from `rng`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from . import (
    boulders,
    courtyard,
    food,
    forest,
    garden,
    nave,
    office,
    primitives,
    room,
    scrapyard,
    street,
    temple,
    vehicles,
    warehouse,
)


@dataclass(frozen=True)
class GeneratorSpec:
    """A named scene generator and the dataset split it feeds."""

    name: str
    split: str
    description: str
    build: Callable[[np.random.Generator], list[trimesh.Trimesh]]


GENERATORS: dict[str, GeneratorSpec] = {
    spec.name: spec
    for spec in (
        GeneratorSpec(
            "courtyard", "train", "colonnade courtyard with porticoes and walls", courtyard.build
        ),
        GeneratorSpec("nave", "train", "vaulted nave with pillars, arcades and aisles", nave.build),
        GeneratorSpec("room", "train", "furnished room with windows and a ceiling", room.build),
        GeneratorSpec(
            "street", "train", "street of buildings, sidewalks, lamp posts", street.build
        ),
        GeneratorSpec("forest", "train", "trees, rocks and logs on rolling terrain", forest.build),
        GeneratorSpec(
            "boulders", "train", "boulder clusters on heightfield terrain", boulders.build
        ),
        GeneratorSpec("food", "train", "dining tables laid with food and tableware", food.build),
        GeneratorSpec(
            "vehicles", "train", "car park with parked vehicles and kerbs", vehicles.build
        ),
        GeneratorSpec(
            "warehouse", "train", "racks of boxes and crates under roof beams", warehouse.build
        ),
        GeneratorSpec("primitives", "train", "field of rotated mixed primitives", primitives.build),
        GeneratorSpec("temple", "test", "peripteral temple with pediment roof", temple.build),
        GeneratorSpec(
            "garden", "test", "hedged garden with paths, fountain, benches", garden.build
        ),
        GeneratorSpec("office", "test", "open-plan office with desks and partitions", office.build),
        GeneratorSpec(
            "scrapyard", "test", "heaps of crushed scrap, tyres, barrels, fence", scrapyard.build
        ),
    )
}


def get_generator(name: str) -> GeneratorSpec:
    """Look up a generator by name; unknown names raise ValueError listing the known ones."""
    try:
        return GENERATORS[name]
    except KeyError:
        known = ", ".join(sorted(GENERATORS))
        raise ValueError(f"unknown generator {name!r}; known: {known}") from None
