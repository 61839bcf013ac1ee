"""Normals from captured depth (`dsgen ingest rgbd`): median angular error against the rendered
Ns of every built-in scene, at 128 x 128, 256 x 256 and 640 x 480, with millimetre depth and with
a Kinect-like sensor, for dsgen's estimator and naive central differences, side by side.

Writes results/rs-normals.md and .json.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_sampler import RESULTS, machine_header, markdown

from dsgen.datasets.ingest import buffers
from dsgen.datasets.ingest_config import IngestConfig, Intrinsics
from dsgen.pipeline.plan import RenderConfig
from dsgen.pipeline.run import render_dataset
from dsgen.sample import decode
from dsgen.scene.recipe import builtin_recipes
from dsgen.storage.shards import read_samples

SIZES = {"128 x 128": (128, 0), "256 x 256": (256, 0), "640 x 480": (640, 80)}
"""Rendered square size and the rows cropped from top and bottom (640 x 640 -> 640 x 480)."""
RANGE = (0.5, 4.5)


def kinect(z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Millimetre depth of a structured-light sensor: noise sigma(z) = 0.0012 + 0.0019 (z -
    0.4)^2 metres, nothing outside 0.5 to 4.5 m."""
    noisy = z + rng.normal(size=z.shape) * (0.0012 + 0.0019 * (z - 0.4) ** 2)
    return np.where((z >= RANGE[0]) & (z <= RANGE[1]), np.round(noisy * 1000) / 1000, 0.0)


def views(size: int, crop: int, work: Path) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """(scene, depth, Ns, K) of view 0 of every built-in scene at `size`, `crop` rows cut."""
    scenes = tuple(builtin_recipes())
    cfg = RenderConfig(effect="ao", scenes=scenes, views=1, test_views=1, val_fraction=0.0,
                       res=size, spp=1, test_spp=1, attributes="Ns,Ps,Ds")  # fmt: skip
    out = work / f"r{size}"
    render_dataset(cfg, out, show_progress=False)
    found = []
    for shard in sorted(out.glob("*/*.tar")):
        for _, members in read_samples(shard):
            a, _, info = decode(members)
            K = np.array(info["camera"]["K"])
            rows = slice(crop, size - crop)
            K[1, 2] -= crop
            mask = a["mask"][rows, :, 0] > 0
            z = a["Ds"][rows, :, 0].astype(np.float64) * mask
            found.append((info["scene"], z, a["Ns"][rows].astype(np.float64), K))
    return found


def angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


def away_from_edges(z: np.ndarray, px: int = 2) -> np.ndarray:
    """Surface pixels at least `px` pixels (Chebyshev) from a rendered depth edge: a step of more
    than 2 % + 1 cm between 4-neighbours, or the silhouette."""
    surface = z > 0
    edge = np.zeros_like(surface)
    for axis in (0, 1):
        a, b = np.moveaxis(z, axis, 0)[1:], np.moveaxis(z, axis, 0)[:-1]
        jump = ((a > 0) != (b > 0)) | (
            (a > 0) & (b > 0) & (np.abs(a - b) > 0.02 * np.minimum(a, b) + 0.01)
        )
        e = np.moveaxis(edge, axis, 0)
        e[1:] |= jump
        e[:-1] |= jump
    grown = edge.copy()
    for _ in range(px):
        g = grown.copy()
        g[1:] |= grown[:-1]
        g[:-1] |= grown[1:]
        grown = g.copy()
        grown[:, 1:] |= g[:, :-1]
        grown[:, :-1] |= g[:, 1:]
    return surface & ~grown


def central_differences(P: np.ndarray) -> np.ndarray:
    du, dv = np.zeros_like(P), np.zeros_like(P)
    du[:, 1:-1], dv[1:-1] = P[:, 2:] - P[:, :-2], P[2:] - P[:-2]
    n = -np.cross(du, dv)
    return np.where((np.sum(n * P, -1) > 0)[..., None], -n, n)


def measure(
    z: np.ndarray, Ns: np.ndarray, K: np.ndarray, judged: np.ndarray, exact: np.ndarray
) -> dict:
    """dsgen's and central differences' errors on depth `z`; `exact`: the rendered float depth,
    whose central differences show how far Ns is from the geometry even before quantisation
    (shading normals of faceted meshes, detail finer than a pixel)."""
    cfg = IngestConfig(src=".", min_depth=0.1, max_depth=20.0)
    k = Intrinsics(K[0, 0], K[1, 1], K[0, 2] - 0.5, K[1, 2] - 0.5)
    t = time.perf_counter()
    got = buffers(z, k, cfg, quantum=0.001)
    seconds = time.perf_counter() - t
    judged = judged & (got["mask"][..., 0] > 0)
    ours = angles(got["Ns"].astype(np.float64), Ns)[judged]
    naive = angles(central_differences(got["Ps"].astype(np.float64)), Ns)[judged]
    exact_P = buffers(exact, k, cfg)["Ps"].astype(np.float64)
    floor = angles(central_differences(exact_P), Ns)[judged]
    return {
        "median": float(np.median(ours)),
        "over5": float(np.mean(ours > 5)),
        "central": float(np.median(naive)),
        "central_over5": float(np.mean(naive > 5)),
        "float_central": float(np.median(floor)),
        "pixels": int(judged.sum()),
        "seconds": seconds,
    }


def main() -> None:
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, (size, crop) in SIZES.items():
            rng = np.random.default_rng(0)
            for scene, z, Ns, K in views(size, crop, Path(tmp)):
                judged = away_from_edges(z)
                mm = np.round(z * 1000) / 1000
                noisy = kinect(z, rng)
                for noise, depth in (("millimetre", mm), ("kinect", noisy)):
                    if not (judged & (depth > 0)).any():
                        continue  # nothing in the sensor's range
                    r = measure(depth, Ns, K, judged & (depth > 0), z)
                    results.setdefault(noise, {}).setdefault(label, {})[scene] = r
                    line = f"{label} {scene:11s} {noise:10s} median {r['median']:5.2f} deg"
                    print(f"{line} (central {r['central']:6.2f}), {r['seconds']:.2f} s",
                          file=sys.stderr)  # fmt: skip
    lines = [*machine_header("Normals from captured depth (bench_rs_normals.py)"), ""]
    lines += [
        "Median angular error (degrees) against the rendered Ns, on surface pixels 2 or more",
        "pixels from a rendered depth edge (Kinect: and in its 0.5 to 4.5 m range); in brackets",
        "the share over 5 degrees. dsgen: `ingest rgbd`'s estimator (adaptive plane fit, then",
        "its bilateral step where the depth is noisier than its quantisation); central:",
        "central differences of the same points; float central: central differences of the",
        "rendered float depth, before any quantisation, which is how far the rendered Ns is",
        "from the geometry the depth holds (shading normals, detail finer than a pixel). Goals:",
        "millimetre <= 2, Kinect <= 4 on every view. Seconds: dsgen's estimate of one frame.",
        "",
    ]
    for noise, by_size in results.items():
        scenes = sorted({scene for r in by_size.values() for scene in r})

        def cell(size: str, scene: str, by_size: dict = by_size) -> str:
            r = by_size[size].get(scene)
            if r is None:
                return "no pixel in range"
            return (
                f"{r['median']:.2f} ({r['over5']:.0%}) / {r['central']:.2f} / "
                f"{r['float_central']:.2f}"
            )

        rows = [[scene, *(cell(s, scene) for s in SIZES)] for scene in scenes]
        worst = [f"{max(r['median'] for r in by_size[s].values()):.2f}" for s in SIZES]
        secs = [f"{np.mean([r['seconds'] for r in by_size[s].values()]):.2f} s" for s in SIZES]
        rows += [["**worst dsgen**", *worst], ["seconds per frame", *secs]]
        columns = ["scene", *(f"{s}: dsgen / central / float central" for s in SIZES)]
        lines += markdown(columns, rows, f"### {noise} depth") + [""]
    (RESULTS / "rs-normals.md").write_text("\n".join(lines))
    (RESULTS / "rs-normals.json").write_text(json.dumps(results, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
