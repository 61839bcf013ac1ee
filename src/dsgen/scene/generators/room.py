"""Furnished room: walls with windows and a door, a ceiling (maybe with a skylight), furniture."""

from __future__ import annotations

import numpy as np
import trimesh

from ._parts import (
    box,
    boxes,
    chair,
    concatenate,
    enclosure,
    finish,
    ground_slab,
    label,
    merge,
    panel,
    placed,
    superellipsoid,
    table,
)


def _ceiling(
    rng: np.random.Generator, half_x: float, half_z: float, height: float
) -> trimesh.Trimesh:
    """Ceiling slab over the room, with a skylight opening half of the time."""
    holes = []
    if rng.random() < 0.5:
        bottom = half_z + 0.2 + rng.uniform(-1.5, 0.5)
        holes = [(float(rng.uniform(-1, 1)), 1.2, bottom, bottom + 1.0)]
    slab = panel(2 * half_x + 0.4, 2 * half_z + 0.4, 0.2, holes)
    slab.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return finish(slab.apply_translation((-half_x - 0.2, height + 0.1, -half_z - 0.2)), "ceiling")


def _dining(rng: np.random.Generator, x: float, z: float) -> list[trimesh.Trimesh]:
    """Table whose west end is at `x`, with chairs around it pulled out by random amounts."""
    width, depth = rng.uniform(1.4, 1.7), rng.uniform(0.8, 1.0)
    x += width / 2
    meshes = [finish(table((x, 0.0, z), width, depth), "table")]
    seats = [(sx * width / 4, -depth / 2 - 0.25, 0.0) for sx in (-1, 1)]
    seats += [(sx * width / 4, depth / 2 + 0.25, np.pi) for sx in (-1, 1)]
    seats += [(-width / 2 - 0.3, 0.0, np.pi / 2), (width / 2 + 0.3, 0.0, -np.pi / 2)]
    for i, (dx, dz, angle) in enumerate(seats):
        pull = rng.uniform(0.0, 0.2)
        pos = (x + dx - pull * np.sin(angle), 0.0, z + dz - pull * np.cos(angle))
        turn = angle + rng.uniform(-0.3, 0.3)
        meshes.append(finish(chair(pos, turn), label("chair", i)))
    return meshes


def _sofa(x: float, z: float, angle: float, length: float) -> list[trimesh.Trimesh]:
    """Sofa frame facing local +z, plus its seat and back cushions as one separate object."""
    frame = [
        box((length, 0.4, 0.9), (0, 0.0, 0)),
        box((length, 0.45, 0.22), (0, 0.4, -0.34)),
        box((0.2, 0.25, 0.9), (-length / 2 + 0.1, 0.4, 0)),
        box((0.2, 0.25, 0.9), (length / 2 - 0.1, 0.4, 0)),
    ]
    count = 2 if length < 1.9 else 3
    width = (length - 0.4) / count
    cushions = []
    for i in range(count):
        cx = -length / 2 + 0.2 + (i + 0.5) * width
        cushions.append(superellipsoid((width - 0.02, 0.18, 0.62), (cx, 0.49, 0.1), 0.35))
        cushions.append(superellipsoid((width - 0.02, 0.45, 0.16), (cx, 0.7, -0.15), 0.35))
    return [
        finish(placed(concatenate(frame), (x, 0.0, z), angle), "sofa"),
        finish(placed(concatenate(cushions), (x, 0.0, z), angle), "cushions"),
    ]


def _shelf(rng: np.random.Generator, x: float, z: float, angle: float) -> list[trimesh.Trimesh]:
    """Bookshelf against a wall (back at local -z) filled with books, one object per shelf row."""
    width, depth, height = rng.uniform(1.4, 2.2), 0.35, rng.uniform(1.8, 2.2)
    levels = int(rng.integers(4, 6))
    ys = np.linspace(0.08, height - 0.03, levels + 1)
    lo = [
        (-width / 2, 0, -depth / 2),
        (width / 2 - 0.03, 0, -depth / 2),
        (-width / 2, 0, -depth / 2),
    ]
    hi = [(-width / 2 + 0.03, height, depth / 2), (width / 2, height, depth / 2)]
    hi.append((width / 2, height, -depth / 2 + 0.02))
    lo += [(-width / 2, y - 0.025, -depth / 2) for y in ys]
    hi += [(width / 2, y, depth / 2) for y in ys]
    meshes = [finish(placed(boxes(np.array(lo), np.array(hi)), (x, 0.0, z), angle), "shelf")]
    for level, y in enumerate(ys[:-1]):
        books = _books(rng, width - 0.1, ys[level + 1] - y - 0.05, depth - 0.06)
        books.apply_translation((0.0, y, 0.01))
        meshes.append(finish(placed(books, (x, 0.0, z), angle), label("books", level)))
    return meshes


def _books(rng: np.random.Generator, width: float, space: float, depth: float) -> trimesh.Trimesh:
    """A row of books of random thickness and height, with gaps, standing along local x."""
    lo: list[tuple[float, float, float]] = []
    hi: list[tuple[float, float, float]] = []
    u = -width / 2
    while u < width / 2 - 0.05:
        thick = rng.uniform(0.02, 0.06)
        if not lo or rng.random() < 0.85:
            tall = rng.uniform(0.55, 0.95) * space
            deep = rng.uniform(0.7, 1.0) * depth
            lo.append((u, 0.0, -depth / 2))
            hi.append((min(u + thick, width / 2), tall, -depth / 2 + deep))
        u += thick + 0.002
    return boxes(np.array(lo), np.array(hi))


def _sideboard(x: float, z: float, width: float) -> trimesh.Trimesh:
    """Low cabinet with a plinth and two door panels on its +z face."""
    parts = [
        box((width - 0.06, 0.08, 0.42), (x, 0.0, z)),
        box((width, 0.72, 0.45), (x, 0.08, z)),
        box((width / 2 - 0.03, 0.6, 0.02), (x - width / 4, 0.14, z + 0.235)),
        box((width / 2 - 0.03, 0.6, 0.02), (x + width / 4, 0.14, z + 0.235)),
    ]
    return merge(parts, "sideboard")


def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """Build one room scene from `rng`; the free area sits between dining and sofa corners."""
    half_x, half_z = rng.uniform(3.9, 4.8), rng.uniform(2.5, 3.25)
    height = rng.uniform(2.6, 3.2)
    window = (float(rng.uniform(-1.0, 1.0)), rng.uniform(1.2, 2.0), 0.9, 2.2)
    holes = {
        "north": [window],
        "west": [(float(rng.uniform(-0.8, 0.8)), 1.0, 0.9, 2.1)] if rng.random() < 0.5 else [],
        "east": [(float(half_z - 0.8), 0.9, 0.0, 2.1)],
    }
    meshes = [ground_slab(2 * half_x + 0.4, 2 * half_z + 0.4, "floor")]
    meshes += enclosure(half_x, half_z, height + 0.2, 0.2, holes)
    meshes.append(_ceiling(rng, half_x, half_z, height))
    meshes.append(
        finish(box((2.4, 0.012, 1.6), (half_x - 1.9, 0.0, rng.uniform(-0.5, 0.5))), "rug")
    )
    meshes += _dining(rng, -half_x + 0.95, rng.uniform(-0.6, 0.6))
    meshes += _sofa(half_x - 0.47, rng.uniform(-0.8, 0.0), -np.pi / 2, rng.uniform(1.7, 2.3))
    coffee = table((half_x - 1.6, 0.0, rng.uniform(-0.4, 0.2)), 0.6, 1.0, 0.42)
    meshes.append(finish(coffee, "coffee_table"))
    meshes += _shelf(rng, rng.uniform(-0.5, 1.0), half_z - 0.18, np.pi)
    meshes.append(_sideboard(rng.uniform(-1.0, 1.0), -half_z + 0.23, rng.uniform(1.2, 1.8)))
    return meshes
