"""The shared-hit estimator (`render/estimate.py`: each pixel's first hit evaluated once, its
samples looped over in one lane) against the per-sample estimator it replaced (one lane per
sample, each tracing its own camera ray): the same mean and the same variance per sample, for
ao, do, gi and ibl on a view of every built-in scene."""

from __future__ import annotations

import numpy as np
import pytest

from dsgen.scene import recipe

SPP = 32
SCENES = sorted(recipe.builtin_recipes())


@pytest.fixture(scope="module")
def views(mi):
    """(RenderScene, view, material table) of one small sampled view per built-in scene."""
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.scene import textures
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    pool = TexturePool(textures.procedural_pool(4, size=32))
    out = []
    for name in SCENES:
        scene = recipe.load(recipe.builtin_recipes()[name])
        rs = RenderScene(scene)
        config = ViewConfig(width=32, height=24, textures=4)
        view = sample_view(scene, 0, 0, config, rs.probe, SurfaceSampler(scene))
        out.append((rs, view, MaterialTable(view.materials, rs.origins, pool, rs.assets)))
    return out


def kernel(effect: str, rs, view, table):
    from dsgen.render.environment import Environment
    from dsgen.render.integrators.ao import ao_radiance
    from dsgen.render.integrators.do import do_radiance
    from dsgen.render.integrators.gi import gi_radiance
    from dsgen.render.integrators.ibl import ibl_radiance
    from dsgen.render.materials import view_materials
    from dsgen.render.shading import point_light

    materials = view_materials(rs, table)
    if effect == "ao":
        return ao_radiance(rs.mi_scene, 1.0, True)
    if effect == "do":
        return do_radiance(rs.mi_scene, Environment.from_name("sky"), 1.0)
    if effect == "gi":
        return gi_radiance(rs.mi_scene, materials, *point_light(view.light), 2.0)
    return ibl_radiance(rs.mi_scene, materials, Environment.from_name("studio"))


def per_sample(mi, camera, scene, radiance, spp: int, seed: int) -> np.ndarray:
    """The estimator before shared hits: one lane per sample, each tracing its pixel-centre
    ray and running both stages of the kernel, summed per pixel by block sums."""
    import drjit as dr

    from dsgen.render.film import sample_rays
    from dsgen.render.shading import primary_hit

    lanes = camera.width * camera.height * spp
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, lanes)
    lane = dr.arange(mi.UInt32, lanes)
    rays = sample_rays(camera, lane // spp, lane % spp, spp, None, None, "centre")
    value = radiance(rays, primary_hit(scene, rays), sampler)
    dr.eval(value)
    total = dr.block_sum(value, spp)
    image = np.stack([np.array(total.x), np.array(total.y), np.array(total.z)], axis=1)
    return (image / spp).reshape(camera.height, camera.width, 3)


def ks_distance(x: np.ndarray, y: np.ndarray) -> float:
    """The two-sample Kolmogorov-Smirnov statistic: the largest gap between the empirical
    distribution functions of x and y."""
    grid = np.concatenate([x, y])
    cdf_x = np.searchsorted(np.sort(x), grid, side="right") / len(x)
    cdf_y = np.searchsorted(np.sort(y), grid, side="right") / len(y)
    return float(np.abs(cdf_x - cdf_y).max())


@pytest.mark.parametrize("effect", ["ao", "do", "gi", "ibl"])
def test_shared_hits_keep_the_mean_and_the_variance_of_per_sample_rays(mi, views, effect):
    """Per scene, two independent estimates of each kind. The two kinds' image means agree
    within Monte Carlo error (|z| < 5). The differences within each pair (whose spread is the
    variance of one estimate) have the same distribution, by a two-sample Kolmogorov-Smirnov
    test at level 1e-4 over all pixels: a distribution-free check, where a ratio of variances
    would swing with do's rare sun samples."""
    from dsgen.render.estimate import estimate

    z, spread_shared, spread_old = [], [], []
    for rs, view, table in views:
        radiance = kernel(effect, rs, view, table)
        cam, scene = view.camera, rs.mi_scene
        a1, a2 = (estimate(cam, scene, radiance, SPP, s).astype(np.float64) for s in (1, 2))
        b1, b2 = (per_sample(mi, cam, scene, radiance, SPP, s) for s in (3, 4))
        va, vb = (a1 - a2) ** 2 / 2, (b1 - b2) ** 2 / 2  # variance of one estimate, per pixel
        se = np.sqrt((va.sum() + vb.sum()) / 2) / va.size
        diff = ((a1 + a2) / 2).mean() - ((b1 + b2) / 2).mean()
        assert se > 0 or diff == 0, (view, effect)
        z.append(diff / se if se > 0 else 0.0)
        spread_shared.append(np.abs(a1 - a2).sum(axis=-1).ravel())  # one value per pixel:
        spread_old.append(np.abs(b1 - b2).sum(axis=-1).ravel())  # its channels share rays
    assert max(abs(v) for v in z) < 5, z
    x, y = np.concatenate(spread_shared), np.concatenate(spread_old)
    critical = np.sqrt(-np.log(1e-4 / 2) / 2) * np.sqrt(2 / len(x))
    assert ks_distance(x, y) < critical, (ks_distance(x, y), critical)
