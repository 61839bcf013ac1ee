"""The `dsgen` command line: parses arguments and calls into the package, nothing else."""

from __future__ import annotations

from pathlib import Path

import typer

app = typer.Typer(
    help="Deep Shading data sets: render attribute buffers and references, preview them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
scenes_app = typer.Typer(help="The scene recipes.", no_args_is_help=True)
app.add_typer(scenes_app, name="scenes")


def _fail(e: Exception) -> None:
    typer.echo(f"dsgen: error: {e}", err=True)
    raise typer.Exit(2)


@app.command()
def render(
    effect: str = typer.Option(..., help="Effect to render: ao."),
    out: Path = typer.Option(..., help="Data set folder (created; an existing one is resumed)."),
    views: int = typer.Option(1000, help="Base views per train scene (train + val)."),
    test_views: int = typer.Option(250, help="Base views per test scene."),
    scenes: str = typer.Option("all", help="Comma-separated: built-in names, train, test, all, recipe paths."),
    res: int = typer.Option(None, help="Image size in pixels (square) [default: the effect's, ao: 512]."),
    spp: int = typer.Option(None, help="Reference spp, train and val [default: the effect's, ao: 64]."),
    test_spp: int = typer.Option(None, help="Reference spp, test [default: the effect's, ao: 1024]."),
    val_fraction: float = typer.Option(0.1, help="Fraction of each train scene's views kept for val."),
    seed: int = typer.Option(0, help="Data set seed; views derive from (seed, scene, view index)."),
    shard_size: int = typer.Option(100, help="Views per shard."),
    attributes: str = typer.Option("inputs", help="Stored buffers: inputs (Table 1 + mask), all, or a list."),
    fov: float = typer.Option(50.0, help="Horizontal field of view of sampled cameras, degrees."),
    texture_prob: float = typer.Option(0.5, help="Chance an object gets a texture from the pool."),
    textures: list[Path] = typer.Option([], help="Image folder added to the texture pool (repeatable)."),
    min_coverage: float = typer.Option(0.6, help="Reject views with fewer surface pixels than this."),
    ao_radius: float = typer.Option(1.0, help="AO: world-space radius, metres."),
    ao_weighting: str = typer.Option("cosine", help="AO: cosine or uniform."),
    variant: str = typer.Option(None, help="Mitsuba variant (default: cuda_ad_rgb if a GPU works, else llvm_ad_rgb)."),
    threads: int = typer.Option(0, help="Renderer threads (0: all cores)."),
):
    """Render attribute buffers and reference images into tar shards."""
    from dsgen import backend
    from dsgen.plan import RenderConfig

    params = {"ao": {"radius": ao_radius, "weighting": ao_weighting}}.get(effect, {})
    cfg = RenderConfig(
        effect=effect, scenes=tuple(scenes.split(",")), views=views, test_views=test_views,
        val_fraction=val_fraction, res=res, spp=spp, test_spp=test_spp, seed=seed,
        shard_size=shard_size, attributes=attributes, fov=fov, texture_prob=texture_prob,
        texture_dirs=tuple(str(t) for t in textures), min_coverage=min_coverage, params=params,
    )
    try:
        cfg.resolved()
        from dsgen.render.run import check_out, render_dataset

        check_out(out)
        backend.variant(variant)
        backend.set_threads(threads)
        report = render_dataset(cfg, out, variant)
    except (ValueError, RuntimeError) as e:
        _fail(e)
    meta = report.manifest
    counts = ", ".join(f"{k} {v}" for k, v in meta["samples"].items())
    typer.echo(f"wrote {out}: {counts} samples in {len(meta['shards'])} shards")
    if report.views:
        typer.echo(
            f"rendered {report.views} views in {report.wall_s:.1f} s "
            f"({report.views / report.wall_s:.2f} views/s, {report.mitsuba_s:.1f} s in Mitsuba)"
        )


@app.command()
def preview(
    dataset: Path = typer.Argument(..., help="A data set folder."),
    n: int = typer.Option(8, help="Samples per split."),
    out: Path = typer.Option(None, help="Folder for the PNGs (default: DATASET/preview)."),
):
    """Write PNG contact sheets: every stored attribute beside the reference, per sample."""
    from dsgen.preview import preview as make

    try:
        paths = make(dataset, n, out)
    except (ValueError, OSError) as e:
        _fail(e)
    for p in paths:
        typer.echo(str(p))


@scenes_app.command("list")
def scenes_list():
    """The built-in scenes: name, split, objects, triangles, description."""
    from dsgen.scene.generators import get_generator
    from dsgen.scene.recipe import builtin_recipes, load

    typer.echo(f"{'name':<12} {'split':<6} {'objects':>7} {'triangles':>10}  description")
    for r in builtin_recipes().values():
        s = load(r)
        desc = get_generator(r.generator).description if r.generator else r.path.name
        typer.echo(f"{r.name:<12} {r.split:<6} {len(s.objects):>7} {s.triangles:>10}  {desc}")


def main():
    app()


if __name__ == "__main__":
    main()
