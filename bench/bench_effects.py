"""Per-effect cost at 256x256 with each effect's default spp, and dof vs. Mitsuba's built-ins.

1. Seconds per view of `dsgen render` for every effect on one scene, end to end (after one
   warm-up view that compiles the kernels), and the share spent in the reference.
2. The dof reference vs. Mitsuba's `thinlens` sensor + `direct` integrator (1 emitter sample, no
   BSDF samples: one shadow ray per sample, as ours) on the same scene, lens and spp, diffuse.
3. The gi reference (one bounce, unlimited radius) vs. Mitsuba's `path` integrator with
   max_depth 3 at the same spp on the same scene (diffuse), and the bounce radiance they agree on.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import cast

import numpy as np
import trimesh
from bench_ao import SCENE, best_of, header

from dsgen import backend
from dsgen.pipeline.config import EffectName

VIEWS = 3


def per_view(effect: str, tmp: Path) -> tuple[float, float, int]:
    """(wall seconds per view, reference seconds per view, spp) over VIEWS views."""
    from dsgen.effects import get_effect
    from dsgen.pipeline.plan import RenderConfig
    from dsgen.pipeline.run import render_dataset
    from dsgen.pipeline.worker import TIMING_DIR

    def run(views: int, out: Path):
        cfg = RenderConfig(
            effect=cast(EffectName, effect),
            scenes=(SCENE,),
            views=views,
            test_views=0,
            val_fraction=0.0,
            res=256,
            shard_size=views,
        )
        return render_dataset(cfg, out, show_progress=False)

    run(1, tmp / f"{effect}-warm")
    report = run(VIEWS, tmp / effect)
    timings = [
        t
        for sidecar in sorted((tmp / effect / TIMING_DIR).rglob("*.json"))
        for t in json.loads(sidecar.read_text()).values()
    ]
    reference = np.mean([t["reference_s"] for t in timings])
    return report.wall_s / VIEWS, float(reference), get_effect(effect).spp


def diffuse_view(tmp: Path):
    """courtyard's view 0 with diffuse untextured materials, as dsgen and as a Mitsuba scene."""
    import mitsuba as mi

    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.scene import recipe
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    scene = recipe.load(recipe.builtin_recipes()[SCENE])
    rs = RenderScene(scene)
    view = sample_view(
        scene, 0, 0, ViewConfig(width=256, height=256), rs.probe, SurfaceSampler(scene)
    )
    diffuse = [dataclasses.replace(m, rspec=(0.0, 0.0, 0.0), texture=-1) for m in view.materials]
    view = dataclasses.replace(view, materials=diffuse)
    table = MaterialTable(diffuse, rs.origins, TexturePool(np.zeros((0, 1, 1, 3))))
    attributes = render_attributes(rs, view.camera, view.light, table)
    shapes = {}
    for k, (o, m) in enumerate(zip(scene.objects, diffuse, strict=True)):
        path = tmp / f"o{k}.ply"
        trimesh.Trimesh(o.vertices, o.faces, process=False).export(path)
        shapes[f"o{k}"] = {
            "type": "ply",
            "filename": str(path),
            "face_normals": True,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(m.rdiff)}},
        }
    light = {
        "type": "point",
        "position": list(view.light.position),
        "intensity": {"type": "rgb", "value": list(view.light.intensity)},
    }
    # Robust intersections as in dsgen's scenes, so both trace the same way.
    mi_scene = mi.load_dict(
        {"type": "scene", "embree_use_robust_intersections": True, **shapes, "light": light}
    )
    return rs, view, table, attributes, mi_scene


def dof_vs_mitsuba(tmp: Path) -> None:
    import mitsuba as mi

    from dsgen.effects.base import Range, ViewContext
    from dsgen.effects.dof import DoFParams, render_through_lens
    from dsgen.render.sensor import sensor_dict

    rs, view, table, attributes, mi_scene = diffuse_view(tmp)
    spp = 256

    def context():
        return ViewContext(rs, view, table, attributes, spp, np.random.default_rng(0))

    lens = render_through_lens(context(), DoFParams(coc=Range(8, 8))).params
    F, R = lens["focus_distance"], lens["aperture_radius"]
    fixed = DoFParams(coc=Range(8, 8), focus=str(F))

    def ours():
        return render_through_lens(context(), fixed).reference

    sensor = sensor_dict(view.camera)
    sensor.update({"type": "thinlens", "aperture_radius": R, "focus_distance": F})
    sensor = mi.load_dict(sensor)
    direct = mi.load_dict({"type": "direct", "emitter_samples": 1, "bsdf_samples": 0})

    def theirs():
        return np.array(mi.render(mi_scene, sensor=sensor, integrator=direct, spp=spp))

    t_ours, t_theirs = best_of(ours, 3), best_of(theirs, 3)
    print(f"\n## 2. dof reference vs Mitsuba thinlens + direct ({SCENE}, 256x256, {spp} spp)")
    print(f"dsgen dof reference                            {t_ours:6.3f} s")
    print(f"mitsuba thinlens + direct (diffuse BSDFs)      {t_theirs:6.3f} s")
    print(f"ratio dsgen / mitsuba                          {t_ours / t_theirs:6.2f}")
    print(f"mean radiance ratio (same scene, diffuse)      {ours().mean() / theirs().mean():6.3f}")


def gi_vs_mitsuba(tmp: Path) -> None:
    import mitsuba as mi

    from dsgen.effects.base import ViewContext
    from dsgen.effects.gi import GIParams, make_renderer
    from dsgen.render.sensor import sensor_dict

    rs, view, table, attributes, mi_scene = diffuse_view(tmp)
    spp = 256
    render = make_renderer(GIParams(radius=1e4))

    def ours():
        ctx = ViewContext(rs, view, table, attributes, spp, np.random.default_rng(0))
        return render(ctx).reference

    sensor = mi.load_dict(sensor_dict(view.camera))
    path3 = mi.load_dict({"type": "path", "max_depth": 3})
    path2 = mi.load_dict({"type": "path", "max_depth": 2})

    def theirs(integrator=path3, seed=0):
        return np.array(
            mi.render(mi_scene, sensor=sensor, integrator=integrator, spp=spp, seed=seed)
        )

    t_ours, t_theirs = best_of(ours, 3), best_of(theirs, 3)
    bounce_ours = (attributes["Rdiff"] * ours()).mean()
    bounce_theirs = (theirs(path3, 1) - theirs(path2, 2)).mean()
    print(f"\n## 3. gi reference vs Mitsuba path, max_depth 3 ({SCENE}, 256x256, {spp} spp)")
    print(f"dsgen gi reference (one bounce)                {t_ours:6.3f} s")
    print(f"mitsuba path max_depth 3 (diffuse BSDFs)       {t_theirs:6.3f} s")
    print(f"ratio dsgen / mitsuba                          {t_ours / t_theirs:6.2f}")
    print(f"bounce radiance ratio: Rdiff*gi / (path3-path2) {bounce_ours / bounce_theirs:6.3f}")


def main() -> None:
    from dsgen.effects import RENDERED

    backend.variant()
    header("dsgen effects benchmark")
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        print(f"\n## 1. seconds per view, {SCENE}, 256x256, default spp, {VIEWS} views")
        for name in RENDERED:
            t0 = time.perf_counter()
            wall, ref, spp = per_view(name, tmp)
            print(
                f"{name:<6} {spp:5d} spp  {wall:6.2f} s/view  (reference {ref:6.2f} s)"
                f"   [{time.perf_counter() - t0:5.1f} s]"
            )
        dof_vs_mitsuba(tmp)
        gi_vs_mitsuba(tmp)


if __name__ == "__main__":
    main()
