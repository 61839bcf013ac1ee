"""The shared-hit estimator (`render/estimate.py`: each pixel's first hit evaluated once, its
samples looped over in one lane) against the per-sample estimator it replaced (one lane per
sample, each tracing its own camera ray), for ao, do, gi and ibl on a view of every built-in
scene: the same values where each lane draws one sample, the same mean and distribution where
lanes loop over several."""

from __future__ import annotations

import numpy as np
import pytest

from dsgen.scene import recipe

pytestmark = pytest.mark.heavy  # its module fixture renders a view of every built-in scene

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
    rays = sample_rays(camera, lane // spp, None, None, False)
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


SLOW = pytest.mark.slow  # the mechanism is one; ao in the CI gate, the other effects with -m slow
EFFECTS = ["ao", *(pytest.param(e, marks=SLOW) for e in ("do", "gi", "ibl"))]


@pytest.mark.parametrize("effect", EFFECTS)
def test_with_one_sample_a_lane_shared_hits_give_the_per_sample_values(mi, views, effect):
    """A small image spreads each pixel's samples over as many lanes (one sample a lane): then
    the shared first hit changes nothing but the work, and the estimate equals the per-sample
    one sample for sample, to float32 rounding of the sums (Monte Carlo noise here is ~1e-2),
    on every built-in scene."""
    from dsgen.render.estimate import LANES, estimate

    for rs, view, table in views:
        assert view.camera.width * view.camera.height * SPP <= LANES
        radiance = kernel(effect, rs, view, table)
        shared = estimate(view.camera, rs.mi_scene, radiance, SPP, 7, sampler="independent")
        old = per_sample(mi, view.camera, rs.mi_scene, radiance, SPP, 7)
        np.testing.assert_allclose(shared, old, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("effect", EFFECTS)
def test_looped_samples_keep_the_mean_and_the_distribution_of_per_sample_rays(
    mi, views, effect, monkeypatch
):
    """With few lanes, each lane loops over 5 or 6 of its pixel's samples, drawn one after
    another from its stream. Per scene, two estimates of each kind (pixels reduced to their
    channel mean, as the channels share rays): the kinds' image means agree within Monte Carlo
    error (|z| < 5, 56 values), and the differences within each pair (whose spread is the
    variance of one estimate) have the same distribution by a two-sample Kolmogorov-Smirnov
    test at level 1e-4: distribution-free, where a ratio of variances would swing with do's
    rare sun samples."""
    from dsgen.render import estimate as module

    monkeypatch.setattr(module, "LANES", 1 << 12)
    z, spread_shared, spread_old = [], [], []
    for rs, view, table in views:
        radiance = kernel(effect, rs, view, table)
        cam, scene = view.camera, rs.mi_scene
        assert -(-module.LANES // (cam.width * cam.height)) < SPP  # several samples a lane
        a1, a2 = (
            module.estimate(cam, scene, radiance, SPP, s, sampler="independent").mean(-1)
            for s in (1, 2)
        )
        b1, b2 = (per_sample(mi, cam, scene, radiance, SPP, s).mean(-1) for s in (3, 4))
        va, vb = (a1 - a2) ** 2 / 2, (b1 - b2) ** 2 / 2  # variance of one estimate, per pixel
        se = np.sqrt((va.sum() + vb.sum()) / 2) / va.size
        diff = ((a1 + a2) / 2).mean() - ((b1 + b2) / 2).mean()
        assert se > 0 or diff == 0, (view, effect)
        z.append(diff / se if se > 0 else 0.0)
        spread_shared.append(np.abs(a1 - a2).ravel())
        spread_old.append(np.abs(b1 - b2).ravel())
    assert max(abs(v) for v in z) < 5, z
    x, y = np.concatenate(spread_shared), np.concatenate(spread_old)
    critical = np.sqrt(-np.log(1e-4 / 2) / 2) * np.sqrt(2 / len(x))
    assert ks_distance(x, y) < critical, (ks_distance(x, y), critical)
