"""A render as a list of independent tasks, one shard each (no renderer imports).

Any subset of the tasks, run in any order and in any process, writes the same shards; a task
whose shard already exists is complete. This is the seam a distributed executor builds on.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from dsgen.effects import get_effect
from dsgen.effects.base import EffectSpec, make_params, params_to_json
from dsgen.scene.model import SceneError
from dsgen.scene.recipe import Recipe, builtin_recipes, parse
from dsgen.schema import REFERENCES, Buffer
from dsgen.seeds import NOISE_REPLICATES, check_sampler
from dsgen.storage.manifest import FORMAT
from dsgen.storage.shards import atomic_write

EffectName = Literal["ao", "gi", "dof", "mb", "sss", "aa", "multi", "ibl", "do", "rs"]
Sampler = Literal["sobol", "independent"]
"""The choices of RenderConfig's fields (the command line lists and completes them)."""
NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
HOLDOUT_SEED = 0x9E3779B9
"""What a held-out set adds to the view seed and to each test scene's generator seed."""
MAX_SPP = 2**31
"""The most samples a pixel can have: the samplers number them in 32-bit integers."""


@dataclass(frozen=True)
class RenderConfig:
    """Everything that determines a data set's bytes; saved as `render.json` beside it."""

    effect: EffectName
    """Effect: ao, gi, dof, mb, sss, aa, multi, ibl or do (see 'dsgen effects')."""
    scenes: tuple[str, ...] = ("all",)
    """Built-in names, train, test, all, or recipe paths."""
    views: int = 1000
    """Base views per train scene (train + val), as in the paper."""
    test_views: int = 250
    """Base views per test scene."""
    val_fraction: float = 0.1
    """Share of each train scene's views kept for val (paper: 6,000 of 60,000)."""
    res: int | None = None
    """Square image size, pixels (default: the effect's, ao 512)."""
    spp: int | None = None
    """Reference spp of train and val (default: the effect's, ao 64)."""
    test_spp: int | None = None
    """Reference spp of test (default: the effect's, ao 1024)."""
    val_spp: int | None = None
    """Reference spp of val (default: --spp). Validation against references as noisy as the train
    ones is capped by their noise; the test spp makes it measure quality."""
    seed: int = 0
    """Data set seed; every view's randomness derives from (seed, scene, view index)."""
    sampler: Sampler = "sobol"
    """How references draw a pixel's samples: sobol (Owen-scrambled, stratified in every pair of
    dimensions; 3.7x to 38x fewer samples than white noise for its error at 64 spp) or
    independent (white noise)."""
    noise: bool = False
    """Store each reference pixel's standard error (ref.exr layer `stderr`), from 4
    independently scrambled replicates; needs spp multiples of 4 and a sampled effect."""
    holdout: bool = False
    """A held-out test set: only the selected test scenes, their generators run with other
    seeds (other layouts) and their views drawn from another seed, all in the test split; for
    checking a result on data that nothing was tuned on (evaluate writes eval-holdout)."""
    shard_size: int = 100
    """Views per shard (one task)."""
    attributes: str = "inputs"
    """Stored buffers: inputs (the effect's Table 1 inputs + mask), all, or a comma-separated
    list."""
    fov: float = 50.0
    """Horizontal field of view of sampled cameras, degrees."""
    texture_prob: float | None = None
    """Chance an object gets a texture (default: the effect's)."""
    texture_dirs: tuple[str, ...] = ()
    """Image folders added to the procedural texture pool."""
    min_coverage: float = 0.6
    """Reject views whose share of surface pixels is below this."""
    params: dict = field(default_factory=dict)
    """Effect parameters (fields of the effect's params dataclass)."""

    def resolved(self) -> RenderConfig:
        """This config with effect defaults filled in and every value checked."""
        spec = get_effect(self.effect)
        if spec.captured:
            spec.make_renderer(spec.params())  # its one-line refusal, pointing to ingest
        for name, value, low in (
            ("views", self.views, 1),
            ("test-views", self.test_views, 0),
            ("spp", self.spp, 1),
            ("test-spp", self.test_spp, 1),
            ("val-spp", self.val_spp, 1),
            ("res", self.res, 8),
            ("shard-size", self.shard_size, 1),
        ):
            if value is not None and value < low:
                raise ValueError(f"--{name} must be >= {low}, got {value}")
            if "spp" in name and value is not None and value > MAX_SPP:
                raise ValueError(
                    f"--{name} {value}: expected at most 2^31 samples per pixel (the sampler "
                    "numbers a pixel's samples in 32 bits)"
                )
        check_sampler(self.sampler)
        if self.noise:
            spps = [self.spp or spec.spp, self.test_spp or spec.test_spp, self.val_spp]
            if spec.samples is not None:
                spps = [spec.samples(make_params(spec, self.params))]
            check_noise(spec, spps)
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"--seed must be in [0, 2^32), got {self.seed}")
        if not 0 <= self.min_coverage <= 1:
            raise ValueError(f"--min-coverage must be in [0, 1], got {self.min_coverage}")
        check_memory(self.res or spec.resolution)
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"--val-fraction must be in [0, 1), got {self.val_fraction}")
        if not 0 < self.fov < 180:
            raise ValueError(f"--fov must be in (0, 180) degrees, got {self.fov}")
        if self.texture_prob is not None and not 0 <= self.texture_prob <= 1:
            raise ValueError(f"--texture-prob must be in [0, 1], got {self.texture_prob}")

        spec.stored(self.attributes)
        for d in self.texture_dirs:
            if not Path(d).is_dir():
                raise ValueError(f"--textures '{d}' is not a folder")
        params = params_to_json(make_params(spec, self.params))
        return dataclasses.replace(
            self,
            res=self.res or spec.resolution,
            spp=self.spp or spec.spp,
            test_spp=self.test_spp or spec.test_spp,
            val_spp=self.val_spp or self.spp or spec.spp,
            texture_prob=spec.texture_prob if self.texture_prob is None else self.texture_prob,
            scenes=tuple(s.strip() for s in self.scenes),
            params=params,
        )

    @property
    def view_seed(self) -> int:
        """The seed of every view's randomness: --seed, moved away for a held-out set."""
        return (self.seed + HOLDOUT_SEED) % 2**32 if self.holdout else self.seed

    @property
    def noise_replicates(self) -> int:
        """Replicates per reference: NOISE_REPLICATES with `noise`, else 0."""
        return NOISE_REPLICATES if self.noise else 0

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["scenes"], d["texture_dirs"] = list(self.scenes), list(self.texture_dirs)
        return d


def check_noise(spec: EffectSpec, spps: list[int | None]) -> None:
    """Refuse `--noise` for an effect whose reference is not sampled, or an spp that the
    replicates cannot split evenly."""
    if not spec.sampled:
        raise ValueError(
            f"--noise: effect {spec.name!r} has a deterministic reference (no Monte Carlo "
            "noise to measure); expected an effect that samples: ao, gi, do, ibl, dof, multi, aa"
        )
    for spp in spps:
        if spp is not None and spp % NOISE_REPLICATES:
            raise ValueError(
                f"--noise: spp {spp} does not split into {NOISE_REPLICATES} replicates; "
                f"expected a multiple of {NOISE_REPLICATES} for --spp, --val-spp and --test-spp "
                "(aa: factor^2)"
            )


BYTES_PER_PIXEL = 4096
"""A generous bound on what one rendered pixel costs in memory (buffers, wavefronts, copies)."""


def check_memory(res: int) -> None:
    """Refuse a --res whose one view would not fit this machine's memory (rather than a Dr.Jit
    allocation error deep in a render)."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    need = res * res * BYTES_PER_PIXEL
    if need > total:
        raise ValueError(
            f"--res {res}: one view needs about {need / 2**30:.0f} GiB, this machine has "
            f"{total / 2**30:.0f} GiB; expected at most {int((total / BYTES_PER_PIXEL) ** 0.5)}"
        )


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
    path = out / "render.json"
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"'{path}' is not valid JSON ({e})") from e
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


def save_config(out: Path, cfg: RenderConfig) -> None:
    """Write `render.json`, or check that an existing one is this same render (resume)."""
    path = out / "render.json"
    check_config(out, cfg)
    if path.exists():
        return
    out.mkdir(parents=True, exist_ok=True)
    saved = {"format": FORMAT, **cfg.to_json()}
    atomic_write(path, json.dumps(saved, indent=2))  # slices may start together
