"""Real and large scenes: load time and per-view times of a built-in scene, pybullet_data's
samurai monastery (125 k triangles, smooth normals) and a generated million-triangle scene, and
the attribute pass against Mitsuba's own `aov` integrator on each, side by side in one run.

Per scene: load (recipe, mesh import, smoothing, Mitsuba scene build), the attribute pass and
Mitsuba's `aov` (position, sh_normal, uv, geo_normal) at 512 x 512, 1 spp, and one AO reference
at 64 spp; the fastest of 5 timed calls after a warm-up.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh
from bench_ao import best_of, header

from dsgen import backend

EXAMPLES = Path(__file__).resolve().parents[1] / "scenes" / "examples"


def million(folder: Path) -> Path:
    """A recipe of a 1.3 M-triangle scene: a finely subdivided ball on a ground slab (PLY)."""
    ball = trimesh.creation.icosphere(8, 1.0)  # 1,310,720 faces
    ball.apply_translation([0, 1.0, 0])
    ground = trimesh.creation.box((8, 0.2, 8))
    ground.apply_translation([0, -0.1, 0])
    ball.export(folder / "ball.ply")
    ground.export(folder / "ground.ply")
    path = folder / "million.toml"
    path.write_text(
        'name = "million"\nsplit = "test"\n[[mesh]]\npath = "ball.ply"\nnormals = "smooth"\n'
        '[[mesh]]\npath = "ground.ply"\n'
    )
    return path


def measure(name: str, r, cfg, pool, ao, aov) -> None:
    """One scene's row: load, attribute pass, Mitsuba aov, ratio, one AO reference."""
    import mitsuba as mi

    from dsgen.effects.base import ViewContext
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable
    from dsgen.render.sensor import sensor_dict
    from dsgen.scene import recipe
    from dsgen.views import SurfaceSampler, sample_view

    t0 = time.perf_counter()
    scene = recipe.load(r)
    rs = RenderScene(scene)
    load_s = time.perf_counter() - t0
    view = sample_view(scene, 0, 0, cfg, rs.probe, SurfaceSampler(scene))
    table = MaterialTable(view.materials, rs.origins, pool, rs.assets)
    t_attr = best_of(lambda: render_attributes(rs, view.camera, view.light, table))
    sensor = mi.load_dict(sensor_dict(view.camera))
    t_aov = best_of(lambda: np.array(mi.render(rs.mi_scene, sensor=sensor, integrator=aov, spp=1)))
    attrs = render_attributes(rs, view.camera, view.light, table)
    ctx = ViewContext(rs, view, table, attrs, 64, np.random.default_rng(0))
    t_ao = best_of(lambda: ao(ctx), repeat=3)
    print(
        f"{name:<10} {scene.triangles:>10,} {load_s:>7.2f} {t_attr * 1e3:>14.1f} "
        f"{t_aov * 1e3:>8.1f} {t_attr / t_aov:>6.2f} {t_ao:>12.2f}",
        flush=True,
    )


def main() -> None:
    backend.variant()
    import mitsuba as mi

    from dsgen.effects.ao import AOParams, make_renderer
    from dsgen.render.materials import TexturePool
    from dsgen.scene import recipe, textures
    from dsgen.views import ViewConfig

    header("bench_assets: real and large scenes, 512 x 512")
    pool = TexturePool(textures.procedural_pool(8))
    cfg = ViewConfig(width=512, height=512, textures=8)
    ao = make_renderer(AOParams())
    aov = mi.load_dict({"type": "aov", "aovs": "p:position,n:sh_normal,uv:uv,g:geo_normal"})
    columns = ("scene", "triangles", "load s", "attributes ms", "aov ms", "ratio", "ao 64 spp s")
    widths = (-10, 10, 7, 14, 8, 6, 12)
    print(
        " ".join(
            f"{c:<{-w}}" if w < 0 else f"{c:>{w}}" for c, w in zip(columns, widths, strict=True)
        )
    )
    with tempfile.TemporaryDirectory() as tmp:
        measure("courtyard", recipe.builtin_recipes()["courtyard"], cfg, pool, ao, aov)
        measure("monastery", recipe.parse(EXAMPLES / "monastery.toml"), cfg, pool, ao, aov)
        measure("million", recipe.parse(million(Path(tmp))), cfg, pool, ao, aov)


if __name__ == "__main__":
    main()
