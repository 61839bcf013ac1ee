"""AO benchmarks, measured side by side in one process (run by `make bench`).

1. dsgen_ao rays/s vs. raw Mitsuba ray casting of the same rays (ray_intersect + ray_test).
2. The attribute pass vs. Mitsuba's built-in `aov` integrator (position, normal, uv) at 1 spp.
3. `dsgen render --effect ao` views/s at 256 and 512 px, 64 spp, and the pipeline overhead:
   end-to-end wall time over the time spent inside Mitsuba calls.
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


def main() -> None:
    variant = backend.variant()
    import drjit as dr
    import mitsuba as mi

    from dsgen.effects.ao import AOParams, make_reference
    from dsgen.plan import RenderConfig, resolve_scenes
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.render.run import render_dataset
    from dsgen.render.sensor import camera_rays, sensor_for
    from dsgen.scene import recipe, textures
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    print(f"# dsgen AO benchmark  {time.strftime('%Y-%m-%d')}  {platform.node()}")
    print(
        f"# {platform.processor() or platform.machine()}, {dr.thread_count()} threads, {variant}, "
        f"mitsuba {mi.__version__}, python {sys.version.split()[0]}"
    )
    scene = recipe.load(resolve_scenes((SCENE,))[0])
    rs = RenderScene(scene)
    pool = textures.pool()
    cfg = ViewConfig(width=256, height=256, textures=len(pool))
    view = sample_view(scene, 0, 0, cfg, rs.probe, SurfaceSampler(scene))
    print(f"# scene {SCENE}: {len(scene.objects)} objects, {scene.triangles} triangles")

    # ---------------- 1. AO integrator vs raw ray casting, same rays ----------------
    w = h = 256
    spp = 64
    render_ao = make_reference(AOParams(radius=1.0))
    t_ao = best_of(lambda: render_ao(rs, view, spp))
    n = w * h * spp
    sampler = mi.load_dict({"type": "independent"})

    def raw():
        sampler.seed(0, n)
        cam = view.camera
        K = cam.K
        idx = dr.arange(mi.UInt32, n) // spp
        px = mi.Point2f(mi.Float(idx % w), mi.Float(idx // w)) + sampler.next_2d()
        d_cam = mi.Vector3f((px.x - K[0, 2]) / K[0, 0], (px.y - K[1, 2]) / K[1, 1], 1.0)
        R = mi.Matrix3f(cam.rotation.astype(np.float32))
        ray = mi.Ray3f(mi.Point3f(*map(float, cam.origin)), dr.normalize(R @ d_cam))
        si = rs.mi_scene.ray_intersect(ray)
        d = mi.Frame3f(si.sh_frame.n).to_world(
            mi.warp.square_to_cosine_hemisphere(sampler.next_2d())
        )
        occ = si.spawn_ray(d)
        occ.maxt = 1.0
        hit = rs.mi_scene.ray_test(occ, si.is_valid())
        return float(dr.sum(dr.select(hit, 0.0, 1.0))[0])

    t_raw = best_of(raw)
    rays = 2 * n
    print("\n## 1. AO integrator vs raw ray casting (256x256, 64 spp, 2 rays per sample)")
    print(f"dsgen_ao via mi.render     {t_ao * 1e3:8.1f} ms   {rays / t_ao / 1e6:7.1f} M rays/s")
    print(f"raw ray_intersect+ray_test {t_raw * 1e3:8.1f} ms   {rays / t_raw / 1e6:7.1f} M rays/s")
    print(f"ratio dsgen_ao / raw        {t_ao / t_raw:8.2f}")

    # ---------------- 2. Attribute pass vs Mitsuba's aov integrator ----------------
    table = MaterialTable(view.materials, rs.origins, TexturePool(pool))
    t_attr = best_of(lambda: render_attributes(rs, view.camera, view.light, table))
    aov = mi.load_dict({"type": "aov", "aovs": "p:position,n:sh_normal,uv:uv,g:geo_normal"})
    sensor = sensor_for(view.camera)
    t_aov = best_of(lambda: np.array(mi.render(rs.mi_scene, sensor=sensor, integrator=aov, spp=1)))
    t_rays = best_of(lambda: np.array(rs.mi_scene.ray_intersect(camera_rays(view.camera)).t))
    print("\n## 2. Attribute pass vs Mitsuba `aov` (256x256, 1 spp)")
    print(f"dsgen attribute pass (12 buffers + shadow ray)  {t_attr * 1e3:7.1f} ms")
    print(f"mitsuba aov position,sh_normal,uv,geo_normal    {t_aov * 1e3:7.1f} ms")
    print(f"ray_intersect of the pixel-centre rays alone    {t_rays * 1e3:7.1f} ms")
    print(f"ratio dsgen / aov                                {t_attr / t_aov:7.2f}")

    # ---------------- 3. End-to-end render: views/s and pipeline overhead ----------------
    print("\n## 3. dsgen render --effect ao (2 train scenes, 64 spp)")
    for res, views in ((256, 24), (512, 8)):
        with tempfile.TemporaryDirectory() as tmp:
            cfg_r = RenderConfig(
                effect="ao",
                scenes=(SCENE, "nave"),
                views=views,
                test_views=0,
                val_fraction=0.0,
                res=res,
                spp=64,
                shard_size=views,
            )
            r = render_dataset(cfg_r, Path(tmp) / "ds", show_progress=False)
            print(
                f"{res}x{res}: {r.views} views in {r.wall_s:6.2f} s = {r.views / r.wall_s:5.2f} "
                f"views/s; inside Mitsuba {r.mitsuba_s:6.2f} s; "
                f"overhead wall/Mitsuba = {r.wall_s / r.mitsuba_s:4.2f}"
            )


if __name__ == "__main__":
    main()
