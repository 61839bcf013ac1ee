"""A whole render: plan the tasks, run those not yet complete, write the manifest."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from dsgen.plan import RenderConfig, Task, plan, resolve_scenes, save_config
from dsgen.storage import manifest


@dataclass(frozen=True)
class RenderReport:
    """What one `render_dataset` call did."""

    manifest: dict
    views: int
    """Views rendered by this call (skipped shards not counted)."""
    wall_s: float
    mitsuba_s: float
    """Seconds inside Mitsuba calls: probe rays, attribute pass, reference."""


def input_files(params: dict) -> dict[str, dict]:
    """Path and sha256 of every file an effect parameter names (the environment map)."""
    from dsgen.scene import envmaps
    from dsgen.storage.shards import sha256

    files = {}
    if "envmap" in params:
        path = envmaps.resolve(params["envmap"]).resolve()
        files["envmap"] = {"path": str(path), "sha256": sha256(path)}
    return files


def check_out(out: Path) -> None:
    """Refuse an output path that exists and is not a folder."""
    if out.exists() and not out.is_dir():
        raise ValueError(
            f"--out '{out}' is a file; expected a folder (new or a data set to resume)"
        )


def render_dataset(
    cfg: RenderConfig,
    out: Path,
    variant: str | None = None,
    show_progress: bool = True,
    tasks: list[Task] | None = None,
) -> RenderReport:
    """Render every task (or `tasks`) of `cfg` into `out`, skipping complete shards."""
    import mitsuba as mi

    from dsgen import __version__
    from dsgen.render.worker import Renderer

    start = time.perf_counter()
    out = Path(out)
    check_out(out)
    cfg = cfg.resolved()
    recipes = resolve_scenes(cfg.scenes)
    all_tasks = plan(cfg, recipes)
    todo = [t for t in (tasks or all_tasks) if not (out / t.shard).exists()]
    renderer = Renderer(cfg, variant)
    renderer.load_scenes({t.scene for t in todo})
    save_config(out, cfg)
    total = sum(t.count for t in all_tasks)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("views  {task.fields[rate]}"),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
        disable=not show_progress,
    ) as progress:
        bar = progress.add_task(f"{cfg.effect} -> {out}", total=total, rate="")
        progress.update(bar, completed=total - sum(t.count for t in todo))

        def tick():
            progress.advance(bar)
            speed = progress.tasks[0].speed
            progress.update(bar, rate=f"{speed:.2f}/s" if speed else "")

        for task in todo:
            renderer.run_task(out, task, tick)
    splits = {}
    for r in recipes:
        for split in ("test",) if r.split == "test" else ("train", "val"):
            splits.setdefault(split, []).append(r.name)
    meta = manifest.write(
        out,
        config=cfg.to_json(),
        attributes=renderer.attrs,
        reference=renderer.ref,
        scenes=splits,
        shards=[t.shard for t in all_tasks],
        versions={"dsgen": __version__, "mitsuba": mi.__version__, "variant": renderer.variant},
        files=input_files(cfg.params),
    )
    return RenderReport(
        meta, sum(t.count for t in todo), time.perf_counter() - start, renderer.render_seconds
    )
