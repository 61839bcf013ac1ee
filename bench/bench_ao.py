"""AO benchmarks, measured side by side in one process (run by `make bench`).

1. The AO reference (dsgen_ao through `estimate`: one primary ray per pixel, one occlusion ray
   per sample) vs. raw Mitsuba casting of a primary and an occlusion ray per sample (what the
   reference traced before its samples shared the pixel's hit), and vs. dsgen_ao through
   Mitsuba's own `mi.render` film (a primary ray per sample too). `bench_rays.py` compares it
   with casting only its own rays.
2. The attribute pass vs. Mitsuba's built-in `aov` integrator (position, normals, uv) at 1 spp.
3. `dsgen render --effect ao` views/s at 256 and 512 px, 64 spp, and the pipeline overhead:
   end-to-end wall time over the time spent in the render-side calls.
"""

from __future__ import annotations

import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dsgen import backend

SCENE = "courtyard"


def best_of(fn, repeat: int = 5) -> float:
    """Fastest of `repeat` timed calls, after one warm-up call (JIT compilation)."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def courtyard_view(size: int = 256, textures: int = 8):
    """(render scene, view 0, its material table, its attributes) of courtyard, with the first
    `textures` procedural textures: the view bench_rays and bench_versions time (calls every
    tree since 37efc90^ has, so that bench_versions' older worker can run it too)."""
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.scene import recipe
    from dsgen.scene import textures as pool
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    scene = recipe.load(recipe.builtin_recipes()[SCENE])
    rs = RenderScene(scene)
    config = ViewConfig(width=size, height=size, textures=textures)
    view = sample_view(scene, 0, 0, config, rs.probe, SurfaceSampler(scene))
    table = MaterialTable(view.materials, rs.origins, TexturePool(pool.procedural_pool(textures)))
    return rs, view, table, render_attributes(rs, view.camera, view.light, table)


def header(title: str) -> None:
    import drjit as dr
    import mitsuba as mi

    print(f"# {title}  {time.strftime('%Y-%m-%d')}  {platform.node()}")
    print(
        f"# {platform.machine()}, {dr.thread_count()} threads, {backend.variant()}, "
        f"mitsuba {mi.__version__}, python {sys.version.split()[0]}"
    )


def main() -> None:
    backend.variant()
    import drjit as dr
    import mitsuba as mi

    from dsgen.effects.ao import AOParams, make_renderer
    from dsgen.effects.base import ViewContext
    from dsgen.pipeline.plan import RenderConfig
    from dsgen.pipeline.run import render_dataset
    from dsgen.render.attributes import render_attributes
    from dsgen.render.film import pixel_centre_rays, sample_rays
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.render.sensor import sensor_dict
    from dsgen.scene import recipe, textures
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    header("dsgen AO benchmark")
    scene = recipe.load(recipe.builtin_recipes()[SCENE])
    rs = RenderScene(scene)
    pool = textures.pool()
    w = h = 256
    spp = 64
    view = sample_view(
        scene,
        0,
        0,
        ViewConfig(width=w, height=h, textures=len(pool)),
        rs.probe,
        SurfaceSampler(scene),
    )
    print(f"# scene {SCENE}: {len(scene.objects)} objects, {scene.triangles} triangles")

    # ---------------- 1. AO reference vs raw ray casting of the same rays ----------------
    ctx = ViewContext(rs, view, None, {}, spp, np.random.default_rng(0))
    render_ao = make_renderer(AOParams(radius=1.0))
    t_ao = best_of(lambda: render_ao(ctx))
    n = w * h * spp
    sampler = mi.load_dict({"type": "independent"})

    def raw():
        sampler.seed(0, n)
        lane = dr.arange(mi.UInt32, n)
        ray = sample_rays(view.camera, lane // spp, sampler, None, False)
        si = rs.mi_scene.ray_intersect(ray, mi.RayFlags.All, True)  # coherent, as dsgen_ao
        local = mi.warp.square_to_cosine_hemisphere(sampler.next_2d())
        occ = si.spawn_ray(mi.Frame3f(si.sh_frame.n).to_world(local))
        occ.maxt = 1.0
        hit = rs.mi_scene.ray_test(occ, si.is_valid())
        return np.array(dr.block_sum(dr.select(hit, 0.0, 1.0), spp))

    t_raw = best_of(raw)
    integrator = mi.load_dict({"type": "dsgen_ao", "radius": 1.0})
    sensor = mi.load_dict(sensor_dict(view.camera))
    t_mi = best_of(
        lambda: np.array(mi.render(rs.mi_scene, sensor=sensor, integrator=integrator, spp=spp))
    )
    per_sample = 2 * n

    def line(label: str, t: float, rays: int) -> str:
        return f"{label:<38}{t * 1e3:8.1f} ms  {rays / t / 1e6:6.1f} M rays/s"

    print(f"\n## 1. AO reference vs raw ray casting ({w}x{h}, {spp} spp)")
    print(line("dsgen AO reference (estimate)", t_ao, w * h + n))
    print(line("raw ray_intersect + ray_test per sample", t_raw, per_sample))
    print(line("dsgen_ao through mi.render", t_mi, per_sample))
    print(f"ratio reference / raw                 {t_ao / t_raw:8.2f}")

    # ---------------- 2. Attribute pass vs Mitsuba's aov integrator ----------------
    table = MaterialTable(view.materials, rs.origins, TexturePool(pool))
    t_attr = best_of(lambda: render_attributes(rs, view.camera, view.light, table))
    aov = mi.load_dict({"type": "aov", "aovs": "p:position,n:sh_normal,uv:uv,g:geo_normal"})
    t_aov = best_of(lambda: np.array(mi.render(rs.mi_scene, sensor=sensor, integrator=aov, spp=1)))
    t_rays = best_of(lambda: np.array(rs.mi_scene.ray_intersect(pixel_centre_rays(view.camera)).t))
    print(f"\n## 2. Attribute pass vs Mitsuba `aov` ({w}x{h}, 1 spp)")
    print(f"dsgen attribute pass (12 buffers + shadow ray)  {t_attr * 1e3:7.1f} ms")
    print(f"mitsuba aov position,sh_normal,uv,geo_normal    {t_aov * 1e3:7.1f} ms")
    print(f"ray_intersect of the pixel-centre rays alone    {t_rays * 1e3:7.1f} ms")
    print(f"ratio dsgen / aov                                {t_attr / t_aov:7.2f}")

    # ---------------- 3. End-to-end render: views/s and pipeline overhead ----------------
    print("\n## 3. dsgen render --effect ao (2 train scenes, 64 spp)")
    for res, views in ((256, 24), (512, 8)):
        with tempfile.TemporaryDirectory() as tmp:
            cfg = RenderConfig(
                effect="ao",
                scenes=(SCENE, "nave"),
                views=views,
                test_views=0,
                val_fraction=0.0,
                res=res,
                spp=64,
                shard_size=views,
            )
            r = render_dataset(cfg, Path(tmp) / "ds", show_progress=False)
            print(
                f"{res}x{res}: {r.views} views in {r.wall_s:6.2f} s = {r.views / r.wall_s:5.2f} "
                f"views/s; render-side {r.mitsuba_s:6.2f} s; "
                f"overhead wall/render-side = {r.wall_s / r.mitsuba_s:4.2f}"
            )


if __name__ == "__main__":
    main()
