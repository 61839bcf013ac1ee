"""A render as a list of independent tasks, one shard each (no renderer imports).

Any subset of the tasks, run in any order and in any process, writes the same shards; a task
whose shard already exists is complete. This is the seam a distributed executor builds on.
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass
from pathlib import Path

from dsgen.effects import get_effect
from dsgen.effects.base import EffectSpec
from dsgen.pipeline.config import HOLDOUT_SEED, RenderConfig
from dsgen.scene.model import SceneError
from dsgen.scene.recipe import Recipe, builtin_recipes, parse
from dsgen.schema import REFERENCES, Buffer
from dsgen.storage.jobs import Runner
from dsgen.storage.manifest import FORMAT

NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")


@dataclass(frozen=True)
class Task:
    """Views [start, start + count) of one scene, written to one shard of one split."""

    split: str
    scene: str
    start: int
    count: int
    spp: int

    @property
    def shard(self) -> str:
        """The shard path relative to the data set folder."""
        return f"{self.split}/{self.scene}-{self.start:06d}.tar"


def resolve_scenes(names: tuple[str, ...]) -> list[Recipe]:
    """Recipes for a --scenes list: built-in names, 'train', 'test', 'all' and recipe paths."""
    builtin = builtin_recipes()
    out: dict[str, Recipe] = {}

    def add(recipe: Recipe) -> None:
        """One recipe per scene name: samples are keyed and seeded by it."""
        known = out.setdefault(recipe.name, recipe)
        if Path(known.path).resolve() != Path(recipe.path).resolve():
            raise SceneError(
                f"scene name {recipe.name!r} of '{recipe.path}' is also the name of "
                f"'{known.path}'; expected names unique within a render (rename one recipe)"
            )

    for name in names:
        name = name.strip()
        if name in ("all", "train", "test"):
            for r in builtin.values():
                if name in ("all", r.split):
                    add(r)
        elif name in builtin:
            add(builtin[name])
        elif name.endswith(".toml") or Path(name).exists():
            add(parse(Path(name)))
        else:
            raise SceneError(
                f"unknown scene {name!r}; known: train, test, all, {', '.join(builtin)} "
                "or a path to a .toml recipe"
            )
    for r in out.values():
        if not NAME_RE.match(r.name):
            raise SceneError(
                f"scene name {r.name!r} ({r.path}) may hold only letters, digits, _ and -"
            )
    if not out:
        raise SceneError("no scenes selected")
    return list(out.values())


def split_views(cfg: RenderConfig, recipe: Recipe) -> dict[str, range]:
    """View indices per split for one scene: train scenes give train then val, test gives test."""
    if recipe.split == "test":
        return {"test": range(cfg.test_views)}
    n_val = round(cfg.views * cfg.val_fraction)
    return {"train": range(cfg.views - n_val), "val": range(cfg.views - n_val, cfg.views)}


def plan(cfg: RenderConfig, recipes: list[Recipe]) -> list[Task]:
    """All tasks of a render, in a fixed order (scene by scene)."""
    tasks = []
    for recipe in recipes:
        for split, views in split_views(cfg, recipe).items():
            spp = {"test": cfg.test_spp, "val": cfg.val_spp}.get(split, cfg.spp)
            if spp is None:  # RenderConfig.resolved fills every spp in
                raise ValueError("plan takes a resolved RenderConfig")
            for start in range(views.start, views.stop, cfg.shard_size):
                count = min(cfg.shard_size, views.stop - start)
                tasks.append(Task(split, recipe.name, start, count, spp))
    return tasks


@dataclass(frozen=True)
class Job:
    """A render resolved once (checked config, effect, scenes, tasks, stored buffers) and passed
    down to the executors, workers and finalize; picklable, so worker processes get it whole."""

    cfg: RenderConfig
    """The config with the effect's defaults filled in (what render.json holds)."""
    spec: EffectSpec
    recipes: dict[str, Recipe]
    """The selected scenes by name, in render order."""
    tasks: tuple[Task, ...]
    """Every task of the full render, scene by scene."""
    stored: tuple[Buffer, ...]
    """Attribute buffers each sample stores, in order."""

    @property
    def reference(self) -> Buffer:
        return REFERENCES[self.spec.reference]

    def scenes_by_split(self) -> dict[str, list[str]]:
        """Scene names per split, as dataset.json lists them."""
        splits: dict[str, list[str]] = {}
        for r in self.recipes.values():
            for split in ("test",) if r.split == "test" else ("train", "val"):
                splits.setdefault(split, []).append(r.name)
        return splits


def resolve(cfg: RenderConfig | Job) -> Job:
    """The job of a render config: defaults filled, every value checked, scenes parsed, tasks
    planned (a Job is returned as it is)."""
    if isinstance(cfg, Job):
        return cfg
    cfg = cfg.resolved()
    spec = get_effect(cfg.effect)
    recipes = resolve_scenes(cfg.scenes)
    if cfg.holdout:
        recipes = holdout_recipes(recipes)
    return Job(
        cfg,
        spec,
        {r.name: r for r in recipes},
        tuple(plan(cfg, recipes)),
        tuple(spec.stored(cfg.attributes)),
    )


def holdout_recipes(recipes: list[Recipe]) -> list[Recipe]:
    """The test scenes among `recipes`, their generators seeded apart (--holdout)."""
    tests = [
        dataclasses.replace(r, seed=r.seed + HOLDOUT_SEED) for r in recipes if r.split == "test"
    ]
    if not tests:
        names = ", ".join(r.name for r in recipes)
        raise SceneError(f"--holdout: none of the scenes ({names}) is a test scene; expected one")
    return tests


def check_config(out: Path, cfg: RenderConfig) -> None:
    """Refuse `cfg` if `out` holds the render.json of a different render (resume, finalize)."""
    path = out / MARKER
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"'{path}' is not valid JSON ({e})") from e
    check_same(out, old, cfg)


def check_same(out: Path, stored: dict, cfg: RenderConfig) -> None:
    """Refuse `cfg` if `stored` (the render.json in `out`) is another render, naming the keys
    that differ, or a render in another format."""
    old = dict(stored)
    found = old.pop("format", 1)
    if found != FORMAT:
        raise ValueError(
            f"'{out}' holds a render begun in dsgen's format {found}; finish it with the dsgen "
            f"that began it and convert it with `dsgen upgrade {out}`, or choose another --out"
        )
    old.setdefault("val_spp", old.get("spp"))  # renders from before --val-spp
    old.setdefault("sampler", "independent")  # and before --sampler
    old.setdefault("noise", False)
    old.setdefault("holdout", False)
    if old != cfg.to_json():
        diff = sorted(k for k in cfg.to_json() if old.get(k) != cfg.to_json()[k])
        raise ValueError(
            f"'{out}' holds a different render (differs in: {', '.join(diff)}); "
            "choose another --out or delete it"
        )


MARKER = "render.json"
"""A render's marker: its resolved config, which a resumed render or a slice must equal."""


def runner(out: Path, cfg: RenderConfig) -> Runner:
    """The job of rendering `cfg` into `out`, claimed by its render.json (slices may start
    together: each writes it atomically, and all write the same)."""
    command = {"format": FORMAT, **cfg.to_json()}
    return Runner("render", out, MARKER, command, lambda stored: check_same(out, stored, cfg))
