"""Runs render tasks in this process: view sampling, attribute pass, reference, shard writing.

EXR encoding and tar writing of one view overlap the rendering of the next.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from dsgen import __version__, backend
from dsgen.effects.base import ViewContext
from dsgen.pipeline.plan import Job, Task
from dsgen.render.attributes import render_attributes
from dsgen.render.geometry import RenderScene
from dsgen.render.materials import MaterialTable, TexturePool
from dsgen.sample import Sample, decode, noise_summary, provenance, sample_key
from dsgen.scene import recipe as recipes
from dsgen.scene import textures
from dsgen.scene.model import Scene
from dsgen.seeds import effect_rng
from dsgen.storage.shards import (
    DamagedShard,
    ShardWriter,
    atomic_write,
    salvage,
    stale_temporaries,
)
from dsgen.views import SurfaceSampler, ViewConfig, check_cameras, sample_view


class TaskRenderer:
    """Renders the views of one render job; keeps the scene it rendered last loaded."""

    def __init__(self, job: Job, variant: str | None = None):
        cfg = self.cfg = job.cfg
        if cfg.res is None or cfg.texture_prob is None:  # RenderConfig.resolved fills them in
            raise ValueError("TaskRenderer takes a resolved RenderConfig")
        self.job = job
        self.variant = backend.variant(variant)
        self.spec = job.spec
        self.effect = self.spec.make_renderer(cfg.params)  # resolved: the params dataclass
        pool = textures.pool([Path(d) for d in cfg.texture_dirs])
        self.textures = TexturePool(pool)
        self.view_cfg = ViewConfig(
            width=cfg.res,
            height=cfg.res,
            fov=cfg.fov,
            min_coverage=cfg.min_coverage,
            texture_prob=cfg.texture_prob,
            textures=len(pool),
        )
        self.attrs, self.ref = list(job.stored), job.reference
        self.timings: dict[str, dict] = {}
        """Seconds per phase of each view rendered, by key (kept out of the shards, whose bytes
        must not depend on the machine's speed)."""
        self.render_seconds = 0.0
        """Seconds spent inside Mitsuba calls (probe rays, attribute pass, reference)."""
        self._scenes: dict[str, Scene] = {}
        self._recipe_json: dict[str, dict] = {}
        self._loaded: tuple[str, RenderScene, SurfaceSampler] | None = None

    def load_scenes(self, names: set[str]) -> None:
        """Load (and so check) the scenes named, their fixed cameras included, before anything
        is rendered or written."""
        for name in sorted(names - self._scenes.keys()):
            scene = recipes.load(self.job.recipes[name])
            if scene.cameras:  # the probe needs the scene built: keep it for the render
                built = (name, RenderScene(scene), SurfaceSampler(scene))
                check_cameras(scene, self.view_cfg, built[1].probe)
                self._loaded = built
            self._scenes[name] = scene

    def scene(self, name: str) -> tuple[RenderScene, SurfaceSampler]:
        """The renderer's copy of a scene; only the one rendered last stays loaded."""
        if self._loaded is None or self._loaded[0] != name:
            self.load_scenes({name})
            scene = self._scenes[name]
            self._loaded = (name, RenderScene(scene), SurfaceSampler(scene))
        return self._loaded[1], self._loaded[2]

    def recipe_json(self, name: str) -> dict:
        """The sample json's `recipe` of a scene (its file hashed once). A worker process may
        ask before it rendered the scene (checking a temporary to resume): load it then."""
        if name not in self._recipe_json:
            self.load_scenes({name})
            recipe = self.job.recipes[name]
            scene = self._scenes[name]
            self._recipe_json[name] = recipes.provenance(recipe.name, recipe.path, scene)
        return self._recipe_json[name]

    def _write(self, writer: ShardWriter, sample: Sample) -> None:
        """Encode a rendered view's buffers and write them (on the encoder thread)."""
        writer.write(sample.key, sample.members(self.attrs, self.ref))

    def render_view(self, task: Task, index: int) -> Sample:
        """View `index` of the task's scene, rendered with the task's spp."""
        cfg = self.cfg
        rs, targets = self.scene(task.scene)
        t0 = time.perf_counter()
        view = sample_view(rs.source, index, self.cfg.view_seed, self.view_cfg, rs.probe, targets)
        t1 = time.perf_counter()
        table = MaterialTable(view.materials, rs.origins, self.textures, rs.assets)
        attributes = render_attributes(rs, view.camera, view.light, table)
        t2 = time.perf_counter()
        rng = effect_rng(self.cfg.view_seed, task.scene, index)
        ctx = ViewContext(
            rs, view, table, attributes, task.spp, rng, cfg.sampler, cfg.noise_replicates
        )
        out = self.effect(ctx)
        attributes.update(out.attributes)
        t3 = time.perf_counter()
        self.render_seconds += t3 - t0
        key = sample_key(task.scene, index)
        meta = provenance(
            view.to_json(),
            key=key,
            split=task.split,
            spp=task.spp,
            sampler=cfg.sampler,
            noise=cfg.noise_replicates,
            reference_noise=noise_summary(out.reference, out.stderr, attributes["mask"]),
            seed=self.cfg.view_seed,
            effect=self.spec.name,
            effect_params=self.cfg.effect_params_json,
            effect_view=out.params,
            recipe=self.recipe_json(task.scene),
            buffers=self.attrs,
            reference=self.ref,
            variant=self.variant,
        )
        self.timings[key] = {"view_s": t1 - t0, "attributes_s": t2 - t1, "reference_s": t3 - t2}
        return Sample(key, attributes, out.reference, meta, out.stderr)

    def run_task(
        self,
        out: Path,
        task: Task,
        on_view: Callable[[], None] = lambda: None,
        on_kept: Callable[[int], None] = lambda n: None,
    ) -> int:
        """Render and write one task's shard, resuming from the complete samples a stopped or
        killed run left in a temporary of it (`resumable`); the views rendered by this call."""
        path = Path(out) / task.shard
        if path.exists():
            return 0
        stale = stale_temporaries(path)
        kept = self.resumable(task, stale)
        with ShardWriter(path, resumable=True) as writer, ThreadPoolExecutor(1) as encoder:
            for key, members in kept:
                writer.write(key, members)
            on_kept(len(kept))
            pending = None
            for index in range(task.start + len(kept), task.start + task.count):
                sample = self.render_view(task, index)
                if pending is not None:
                    pending.result()
                pending = encoder.submit(self._write, writer, sample)
                on_view()
            if pending is not None:
                pending.result()
        for tmp in stale:  # their samples are in the shard now
            tmp.unlink(missing_ok=True)
        keys = [sample_key(task.scene, i) for i in range(task.start, task.start + task.count)]
        timing = timing_path(out, task.shard)
        timing.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(
            timing,
            json.dumps({k: self.timings.pop(k) for k in keys if k in self.timings}, indent=1),
        )
        return task.count - len(kept)

    def resumable(self, task: Task, stale: list[Path]) -> list[tuple[str, dict[str, bytes]]]:
        """The longest run of samples, from the task's first view on, that one of the stale
        temporaries of its shard holds complete and as this render writes them: whole tar
        members, decodable EXRs, the expected key and view, and the json of this render (its
        effect, parameters, spp, sampler, noise, seed, recipe, buffers, variant and dsgen). A
        temporary of another render is discarded with a message; a cut last sample is
        dropped."""
        best: list[tuple[str, dict[str, bytes]]] = []
        for tmp in stale:
            good = []
            for i, (key, members) in enumerate(salvage(tmp)):
                why = self._mismatch(task, task.start + i, key, members)
                if why == "incomplete":
                    break
                if why:
                    print(
                        f"dsgen: discarding '{tmp}' from view {task.start + i} on: {why}",
                        file=sys.stderr,
                    )
                    break
                good.append((key, members))
            best = good if len(good) > len(best) else best
        return best[: task.count]

    def _mismatch(self, task: Task, index: int, key: str, members: dict[str, bytes]) -> str:
        """'' if a salvaged sample is view `index` of this render, 'incomplete' if it is cut,
        else what differs."""
        if set(members) != {"attrs.exr", "ref.exr", "json"}:
            return "incomplete"
        if key != sample_key(task.scene, index):
            return f"sample {key!r} where {sample_key(task.scene, index)!r} belongs"
        try:
            _, _, meta = decode(members)
        except DamagedShard:
            return "incomplete"
        want = {
            "split": task.split,
            "spp": task.spp,
            "sampler": self.cfg.sampler,
            "noise_replicates": self.cfg.noise_replicates,
            "seed": self.cfg.view_seed,
            "effect": self.spec.name,
            "effect_params": self.cfg.effect_params_json,
            "recipe": self.recipe_json(task.scene),
            "attributes": [b.name for b in self.attrs],
            "reference": self.ref.name,
            "dsgen": __version__,
            "variant": self.variant,
            "view": index,
        }
        differ = sorted(k for k, v in want.items() if meta.get(k) != v)
        return f"rendered with another configuration ({', '.join(differ)})" if differ else ""


TIMING_DIR = "timing"
"""Folder of a data set with each shard's render seconds per view (`timing/<split>/<name>.json`)."""


def timing_path(out: Path, shard: str) -> Path:
    return Path(out) / TIMING_DIR / Path(shard).with_suffix(".json")
