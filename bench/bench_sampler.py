"""Sampler benchmark (run by `make bench`): the sobol sampler against Mitsuba's `independent`,
side by side in one process, on one view each of courtyard and room at 128 x 128.

Per effect: RMSE over surface pixels against a converged render of the same view (sobol at
`CONVERGED` spp) at 16, 64 and 256 spp for both samplers; the equal-error sample factor at 64 spp
(how many times 64 spp `independent` needs to reach sobol's 64-spp error, from a log-log fit of
its three errors); the worst 1 % of pixels' share of the squared error; and seconds per view at
64 spp (fastest of 7 after a warm-up, the two samplers alternating). aa's references are its
factor^2 points per pixel (4, 8 and 16 per axis), its error over all pixels. Last, mb's
shutter instants (no sampler: every pixel of a view shares them) against 1024 instants, and the
samplers' own cost per sample (a kernel that only draws). Writes
`results/sampler.md` and `results/sampler.json` with date, machine and commit.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from dsgen import backend
from dsgen.seeds import NOISE_REPLICATES

SCENES = ("courtyard", "room")
EFFECTS = ("ao", "dof", "gi", "ibl", "do", "multi", "aa")
SPPS = (16, 64, 256)
CONVERGED = 8192
"""spp of the converged render (sobol)."""
OLD_DEFAULTS = {"ao": (64, 1024), "aa": (64, 64)}
"""(train, test) spp each effect had before the sampler, with `independent` (others: 256, 2048)."""
ROUNDS = 7
"""Alternating timed rounds per sampler; the fastest of each is its time."""
TARGETS = {"ao": 4.0, "dof": 5.0, "gi": 3.0, "ibl": 1.7, "do": 2.0}
"""Issue 27's equal-error factors at 64 spp."""
RESULTS = Path(__file__).parent / "results"


def view(scene_name: str, effect: str, size: int):
    """(render scene, view 0, material table, attributes) of a built-in scene."""
    from dsgen.effects import get_effect
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.scene import recipe
    from dsgen.scene import textures as pool
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    scene = recipe.load(recipe.builtin_recipes()[scene_name])
    rs = RenderScene(scene)
    spec = get_effect(effect)
    config = ViewConfig(width=size, height=size, texture_prob=spec.texture_prob, textures=8)
    v = sample_view(scene, 0, 0, config, rs.probe, SurfaceSampler(scene))
    table = MaterialTable(v.materials, rs.origins, TexturePool(pool.procedural_pool(8)))
    return rs, v, table, render_attributes(rs, v.camera, v.light, table)


def renderer(scene_name: str, effect: str, size: int):
    """render(spp, sampler) -> (H, W, C) reference, and the surface mask."""
    from dsgen.effects import get_effect
    from dsgen.effects.base import ViewContext
    from dsgen.seeds import effect_rng

    spec = get_effect(effect)
    rs, v, table, attributes = view(scene_name, effect, size)

    def render(spp: int, sampler: str, noise: int = 0, **params):
        """The reference; with `noise` replicates, (reference, standard error)."""
        rng = effect_rng(0, scene_name, 0)  # the same lens or motion in every call
        ctx = ViewContext(rs, v, table, attributes, spp, rng, sampler, noise)
        if effect == "aa":  # aa's own kernel at any spp (its factor stops at 32 per axis)
            from dsgen.render.shading import shade

            image, error = ctx.estimate(shade(rs, table, v.light), jitter=True)
            return (image, error) if noise else image
        out = spec.make_renderer(spec.params(**params))(ctx)
        return (out.reference, out.stderr) if noise else out.reference

    # aa's edges against the background count too
    every = np.ones(attributes["mask"].shape[:2], bool)
    return render, every if effect == "aa" else attributes["mask"][..., 0] > 0


def errors(image: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """(RMSE over surface pixels and channels, worst 1 % of pixels' share of squared error)."""
    e2 = ((image - truth) ** 2).sum(-1)[mask]
    worst = np.sort(e2)[::-1][: max(1, len(e2) // 100)]
    return float(np.sqrt(e2.mean() / image.shape[-1])), float(worst.sum() / max(e2.sum(), 1e-30))


def factor(white: dict[int, float], target: float, spp: int = 64) -> float:
    """How many times `spp` independent samples reach RMSE `target`: log-log fit of its errors."""
    x, y = np.log(list(white)), np.log(list(white.values()))
    slope, offset = np.polyfit(x, y, 1)
    return float(np.exp((np.log(target) - offset) / slope) / spp)


def timed(fn, repeat: int = 3) -> float:
    return min(_once(fn) for _ in range(repeat))


def _once(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def measure(effect: str, size: int) -> dict:
    from dsgen.effects import get_effect

    rows = {}
    for scene in SCENES:
        render, mask = renderer(scene, effect, size)
        truth = render(CONVERGED, "sobol")
        row: dict = {"rmse": {}, "worst1": {}}
        for sampler in ("independent", "sobol"):
            row["rmse"][sampler], row["worst1"][sampler] = {}, {}
            for spp in SPPS:
                rmse, worst = errors(render(spp, sampler), truth, mask)
                row["rmse"][sampler][spp], row["worst1"][sampler][spp] = rmse, worst
        row["factor64"] = factor(row["rmse"]["independent"], row["rmse"]["sobol"][64])
        spec = get_effect(effect)
        old = OLD_DEFAULTS.get(effect, (256, 2048))
        row["defaults"] = {
            "before": {spp: errors(render(spp, "independent"), truth, mask)[0] for spp in old},
            "now": {
                spp: errors(render(spp, "sobol"), truth, mask)[0]
                for spp in (spec.spp, spec.test_spp)
            },
        }
        render(64, "independent"), render(64, "sobol")  # warm-up: compile both kernels
        seconds: dict[str, list[float]] = {"independent": [], "sobol": []}
        for _ in range(ROUNDS):
            for sampler in seconds:
                seconds[sampler].append(_once(lambda s=sampler, r=render: r(64, s)))
        row["seconds64"] = {s: min(t) for s, t in seconds.items()}
        image, stderr = render(64, "sobol", noise=NOISE_REPLICATES)
        noisy = errors(image, truth, mask)[0]
        row["noise64"] = {
            "rmse": noisy,
            "mse_ratio": (noisy / row["rmse"]["sobol"][64]) ** 2,
            "stderr_over_error": float(np.sqrt(np.mean(stderr[mask] ** 2)) / noisy),
        }
        rows[scene] = row
        print(f"  {effect} {scene}: factor {row['factor64']:.2f}", file=sys.stderr)
    return rows


def measure_draws(size: int, spp: int = 256) -> dict[str, float]:
    """ns per sample of the samplers alone: a kernel that only makes two 2D draws per sample
    (as ibl and do do) on an empty scene, fastest of 10 alternating rounds."""
    import mitsuba as mi

    from dsgen.camera import Camera, look_at
    from dsgen.render.estimate import estimate
    from dsgen.render.shading import Radiance

    camera = Camera(look_at([0, 2, 3], [0, 0, 0]), 50.0, size, size)
    scene = mi.load_dict({"type": "scene"})

    def sample(state, draws):
        a, b = draws.next_2d(), draws.next_2d()
        return mi.Color3f(a.x * b.y, a.y, b.x)

    kernel = Radiance(lambda ray, first: first[1], sample)
    seconds: dict[str, list[float]] = {"independent": [], "sobol": []}
    for sampler in seconds:
        estimate(camera, scene, kernel, spp, 0, sampler=sampler)  # compile
    for _ in range(10):
        for sampler in seconds:
            run = lambda s=sampler: estimate(camera, scene, kernel, spp, 0, sampler=s)  # noqa: E731
            seconds[sampler].append(_once(run))
    return {s: min(t) / (size * size * spp) * 1e9 for s, t in seconds.items()}


MB_TIMES = (8, 16, 32, 64, 128)


def measure_mb(size: int) -> dict:
    """mb's shutter instants (shared by every pixel of a view): RMSE over all pixels, and over
    the pixels motion changes, against 1024 instants, and seconds per view, on courtyard."""
    render, _ = renderer("courtyard", "mb", size)
    truth, still = render(1024, "sobol", times=1024), render(1, "sobol", times=1)
    moving = np.abs(truth - still).max(-1) > 1e-3
    rows: dict[int, dict[str, float]] = {}
    out = {"moving_pixels": int(moving.sum()), "rows": rows}
    for times in MB_TIMES:
        t = time.perf_counter()
        image = render(1024, "sobol", times=times)
        seconds = time.perf_counter() - t
        e2 = ((image - truth) ** 2).mean(-1)
        rows[times] = {
            "rmse": float(np.sqrt(e2.mean())),
            "rmse_moving": float(np.sqrt(e2[moving].mean())),
            "seconds": seconds,
        }
    return out


def markdown(columns: list[str], rows: list[list[str]], title: str = "") -> list[str]:
    """A Markdown table's lines, under a title line and a blank one where there is a title."""
    return [
        *([title, ""] if title else []),
        "| " + " | ".join(columns) + " |",
        "|" + " --- |" * len(columns),
        *("| " + " | ".join(row) + " |" for row in rows),
    ]


def per_view(results: dict, cells) -> list[list[str]]:
    """One row per (effect, scene): its names, then `cells(effect, row)`."""
    return [
        [effect, scene, *cells(effect, r)]
        for effect, rows in results.items()
        for scene, r in rows.items()
    ]


def defaults_table(results: dict) -> list[str]:
    def cells(effect, r):
        return [
            f"{' / '.join(str(s) for s in d)}: {' / '.join(f'{v:.4f}' for v in d.values())}"
            for d in (r["defaults"]["before"], r["defaults"]["now"])
        ]

    return markdown(
        ["effect", "scene", "before: spp, RMSE train / test", "now: spp, RMSE train / test"],
        per_view(results, cells),
        "Default train / test spp: RMSE before the sampler (independent) and now (sobol)",
    )


def noise_table(results: dict) -> list[str]:
    def cells(effect, r):
        n = r["noise64"]
        return [
            f"{r['rmse']['sobol'][64]:.4f} / {n['rmse']:.4f}",
            f"{n['mse_ratio']:.2f}",
            f"{n['stderr_over_error']:.2f}",
        ]

    return markdown(
        ["effect", "scene", "RMSE one net / replicates", "MSE ratio", "RMS stored stderr / RMSE"],
        per_view(results, cells),
        f"--noise at 64 spp, sobol: {NOISE_REPLICATES} replicates of {64 // NOISE_REPLICATES}",
    )


def mb_table(mb: dict) -> list[str]:
    rows = [
        [str(t), f"{r['rmse']:.5f}", f"{r['rmse_moving']:.5f}", f"{r['seconds']:.2f}"]
        for t, r in mb["rows"].items()
    ]
    return markdown(
        ["instants", "RMSE, all pixels", "RMSE, moving pixels", "s per view"],
        rows,
        f"mb, courtyard: shutter instants against 1024 ({mb['moving_pixels']} pixels move)",
    )


def table(results: dict) -> list[str]:
    def cells(effect, r):
        ind, sob, t = r["rmse"]["independent"], r["rmse"]["sobol"], r["seconds64"]
        target = TARGETS.get(effect)
        return [
            " / ".join(f"{ind[s]:.4f}" for s in SPPS),
            " / ".join(f"{sob[s]:.4f}" for s in SPPS),
            f"{r['factor64']:.2f}" + (f" (>= {target})" if target else ""),
            f"{r['worst1']['independent'][64]:.0%} / {r['worst1']['sobol'][64]:.0%}",
            f"{t['independent']:.3f} / {t['sobol']:.3f} ({t['sobol'] / t['independent']:.2f})",
        ]

    columns = ["effect", "scene", "RMSE independent 16 / 64 / 256", "RMSE sobol 16 / 64 / 256"]
    columns += ["factor at 64 (target)", "worst 1 % share at 64, ind. / sobol"]
    columns += ["s per view at 64, ind. / sobol (ratio)"]
    return markdown(columns, per_view(results, cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--effects", default=",".join(EFFECTS), help="comma-separated effects")
    parser.add_argument("--size", type=int, default=128, help="image size, pixels")
    args = parser.parse_args()
    effects = [e.strip() for e in args.effects.split(",")]
    for e in effects:
        if e not in EFFECTS:
            print(
                f"--effects: unknown effect {e!r}; expected some of: {', '.join(EFFECTS)}",
                file=sys.stderr,
            )
            sys.exit(2)
    if args.size < 16:
        print(f"--size {args.size}: expected at least 16 pixels", file=sys.stderr)
        sys.exit(2)
    backend.variant()
    results = {e: measure(e, args.size) for e in effects}
    mb = measure_mb(args.size)
    draws = measure_draws(args.size)
    head = machine_header(f"sampler: sobol vs independent, {args.size} x {args.size}")
    lines = [
        *head,
        "",
        *table(results),
        "",
        *defaults_table(results),
        "",
        *noise_table(results),
        "",
        *mb_table(mb),
        "",
        "The samplers alone, two 2D draws a sample (256 spp, empty scene): "
        + ", ".join(f"{s} {ns:.2f} ns" for s, ns in draws.items())
        + " a sample",
    ]
    print("\n".join(lines))
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "sampler.md").write_text("\n".join(lines) + "\n")
    (RESULTS / "sampler.json").write_text(
        json.dumps(
            {"header": head, "size": args.size, "results": results, "mb": mb, "draws_ns": draws},
            indent=1,
        )
    )


def machine_header(title: str) -> list[str]:
    """Date, host, CPU model, threads, variant, versions and commit, as '#' lines."""
    import platform
    import subprocess

    import drjit as dr
    import mitsuba as mi

    cpu = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        ),
        platform.processor(),
    )
    git = ["git", "-C", str(Path(__file__).parent)]
    rev = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run([*git, "status", "--porcelain", "-uno"], capture_output=True, text=True)
    commit = (rev.stdout.strip() or "unknown") + (" (uncommitted changes)" if dirty.stdout else "")
    return [
        f"# {title}  {time.strftime('%Y-%m-%d')}  {platform.node()}",
        f"# {cpu}, {dr.thread_count()} threads, {backend.variant()}, mitsuba {mi.__version__}, "
        f"python {sys.version.split()[0]}",
        f"# commit {commit}",
    ]


if __name__ == "__main__":
    main()
