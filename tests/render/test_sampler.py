"""The sobol sampler (`render/sampler.py`): its points are nets in every draw, decorrelated
between draws and pixels, the same however a pixel's samples are split; every sampled effect's
reference is unbiased against white noise, its errors are uncorrelated between neighbouring
pixels with a flat spectrum, AO's error falls faster than 1 / sqrt(spp), and `--noise`'s
standard errors match the errors they stand for."""

from __future__ import annotations

import numpy as np
import pytest

SAMPLED = ("ao", "gi", "do", "ibl", "dof", "multi")


def points(mi, pixels: int, spp: int, draws: int, seed: int = 3) -> np.ndarray:
    """(draws, pixels, spp, 2) sobol points: 2D draws, one after another, of each sample."""
    from dsgen.render.sampler import Sobol, pixel_seed

    lane = np.arange(pixels * spp, dtype=np.uint32)
    sampler = Sobol(pixel_seed(seed, mi.UInt32(lane // spp)), mi.UInt32(lane % spp))
    out = []
    for _ in range(draws):
        p = sampler.next_2d()
        out.append(np.stack([np.array(p.x), np.array(p.y)], -1).reshape(pixels, spp, 2))
    return np.stack(out)


def test_a_pixels_points_are_a_net_in_every_draw(mi):
    """64 points of a pixel put exactly one point in every elementary interval of area 1/64
    (all 7 shapes, 2^a x 2^(6-a)), in each of 6 draws, for 50 pixels; all lie in [0, 1)."""
    p = points(mi, 50, 64, 6)
    assert p.min() >= 0 and p.max() < 1
    for a in range(7):
        cells = np.floor(p[..., 0] * 2**a) * 2 ** (6 - a) + np.floor(p[..., 1] * 2 ** (6 - a))
        counts = np.sort(cells, axis=-1)
        assert (np.diff(counts, axis=-1) > 0).all(), a


def test_draws_and_pixels_are_decorrelated(mi):
    """The shuffles and scrambles differ per draw and per pixel: across 500 pixels of 64
    samples, a sample's coordinates in two draws, and the same sample index in neighbouring
    pixels, are uncorrelated (|r| < 0.03, about 5 standard errors), and no two draws pair their
    points alike (the flaw of unshuffled padding)."""
    p = points(mi, 500, 64, 4)
    flat = p.reshape(4, -1, 2)
    for a in range(4):
        for b in range(a + 1, 4):
            for c in range(2):
                r = np.corrcoef(flat[a, :, c], flat[b, :, c])[0, 1]
                assert abs(r) < 0.03, (a, b, c, r)
            assert not np.allclose(p[a], p[b])
    neighbours = np.corrcoef(p[0, :-1, :, 0].ravel(), p[0, 1:, :, 0].ravel())[0, 1]
    assert abs(neighbours) < 0.03, neighbours


@pytest.mark.parametrize("spp", [1, 3, 5, 48, 100])
def test_any_spp_gives_uniform_points(mi, spp):
    """Whatever spp (powers of two or not), every point is uniform on its own: over 4096 pixels
    the points of two draws fill a 16 x 16 grid evenly (chi-square, 255 degrees of freedom, at
    about 6 standard deviations)."""
    p = points(mi, 4096, spp, 2, seed=11)
    for draw in p:
        cells = (np.floor(draw[..., 0] * 16) * 16 + np.floor(draw[..., 1] * 16)).ravel()
        counts = np.bincount(cells.astype(int), minlength=256)
        expected = counts.sum() / 256
        chi2 = ((counts - expected) ** 2 / expected).sum()
        assert chi2 < 255 + 6 * np.sqrt(2 * 255), chi2


@pytest.fixture(scope="module")
def courtyard(mi):
    """Renders of one 64 x 64 courtyard view per effect: render(effect, spp, sampler, seed)."""
    from types import SimpleNamespace

    from dsgen.effects import get_effect
    from dsgen.effects.base import ViewContext
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.scene import recipe, textures
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    scene = recipe.load(recipe.builtin_recipes()["courtyard"])
    rs = RenderScene(scene)
    pool = TexturePool(textures.procedural_pool(4, size=32))
    config = ViewConfig(width=64, height=64, textures=4, texture_prob=1.0)
    view = sample_view(scene, 0, 0, config, rs.probe, SurfaceSampler(scene))
    table = MaterialTable(view.materials, rs.origins, pool, rs.assets)
    attributes = render_attributes(rs, view.camera, view.light, table)
    renderers = {e: get_effect(e).make_renderer(get_effect(e).params()) for e in SAMPLED}

    def render(effect, spp, sampler, seed, noise=0):
        seeded = SimpleNamespace(camera=view.camera, light=view.light, seed=seed)
        rng = np.random.default_rng(5)  # the same lens in every render
        ctx = ViewContext(rs, seeded, table, attributes, spp, rng, sampler, noise)
        out = renderers[effect](ctx)
        return (out.reference, out.stderr) if noise else out.reference

    render.mask = attributes["mask"][..., 0] > 0
    return render


def blocks(image: np.ndarray) -> np.ndarray:
    """8 x 8 block means of an (H, W, C) image, channels averaged: (H / 8, W / 8)."""
    h, w = image.shape[:2]
    return image.mean(-1).reshape(h // 8, 8, w // 8, 8).mean((1, 3))


@pytest.mark.heavy
@pytest.mark.parametrize("effect", SAMPLED)
def test_sobol_block_means_agree_with_white_noise(courtyard, effect):
    """At 256 spp, each 8 x 8 block mean of the sobol reference (4 seeds) agrees with white
    noise's (16 seeds) within their noise (|z| < 5.5 on all 64 blocks, the spread over seeds
    giving each mean's error), and so does the image mean (|z| < 4)."""
    ind = np.stack([blocks(courtyard(effect, 256, "independent", s)) for s in range(16)])
    sob = np.stack([blocks(courtyard(effect, 256, "sobol", 100 + s)) for s in range(4)])
    var = ind.var(0, ddof=1) / len(ind) + sob.var(0, ddof=1) / len(sob)
    diff = sob.mean(0) - ind.mean(0)
    z = diff / np.sqrt(np.maximum(var, 1e-20))
    assert np.abs(z[var > 0]).max() < 5.5, z
    assert (diff[var == 0] == 0).all()
    whole = ind.mean((1, 2)), sob.mean((1, 2))
    se = np.sqrt(whole[0].var(ddof=1) / 16 + whole[1].var(ddof=1) / 4)
    assert abs(whole[1].mean() - whole[0].mean()) < 4 * se + 1e-7


@pytest.mark.heavy
@pytest.mark.parametrize("effect", SAMPLED)
def test_sobol_errors_are_uncorrelated_between_neighbours_with_a_flat_spectrum(courtyard, effect):
    """The difference of two sobol renders (two seeds, 64 spp: the sum of two independent
    errors) is uncorrelated between horizontal and vertical neighbours (|r| <= 0.05, about 3
    standard errors over 16 renders' pairs) and its power spectrum is flat: each of four rings
    of spatial frequency holds the mean power within 25 % (white noise's errors, for
    comparison, pass the same test)."""
    d = np.stack(
        [courtyard(effect, 64, "sobol", 2 * s) - courtyard(effect, 64, "sobol", 2 * s + 1)
         for s in range(8)]
    ).mean(-1)  # fmt: skip
    for a, b in ((d[:, :, :-1], d[:, :, 1:]), (d[:, :-1], d[:, 1:])):
        r = np.corrcoef(a.ravel(), b.ravel())[0, 1]
        assert abs(r) <= 0.05, r
    power = (np.abs(np.fft.fft2(d)) ** 2).mean(0)
    k = np.hypot(*np.meshgrid(np.fft.fftfreq(64), np.fft.fftfreq(64), indexing="ij"))
    rings = [power[(k > lo) & (k <= lo + 0.125)].mean() for lo in (0.0, 0.125, 0.25, 0.375)]
    assert max(rings) / min(rings) < 1.25 and power[k > 0].mean() > 0, rings


@pytest.mark.heavy
def test_sobol_ao_error_falls_faster_than_one_over_sqrt_spp(courtyard):
    """Against a 4096-spp render, white noise's error falls 4x from 16 to 256 spp (1 / sqrt);
    sobol's falls more than 6x (7.5x measured), and is at 64 spp below half of white noise's."""
    truth = courtyard("ao", 4096, "sobol", 999)
    m = courtyard.mask

    def rmse(spp, sampler):
        return np.sqrt(np.mean([(courtyard("ao", spp, sampler, s)[m] - truth[m]) ** 2
                                for s in range(4)]))  # fmt: skip

    white, sobol = (
        {s: rmse(s, "independent") for s in (16, 256)},
        {s: rmse(s, "sobol") for s in (16, 64, 256)},
    )
    assert 3.3 < white[16] / white[256] < 4.7, white
    assert sobol[16] / sobol[256] > 6, sobol
    assert sobol[64] < 0.5 * rmse(64, "independent"), sobol


@pytest.mark.heavy
@pytest.mark.parametrize("sampler", ["sobol", "independent"])
@pytest.mark.parametrize("effect", ["ao", "dof"])
def test_noise_replicates_give_the_error_they_stand_for(courtyard, effect, sampler):
    """`--noise`'s standard errors (4 replicates) match the actual error against a converged
    render: their mean square is the mean squared error within 25 % over the surface, for
    white noise and for scrambled nets (where one point set's sample variance would overstate
    it several times)."""
    truth = courtyard(effect, 4096, "sobol", 999)
    m = courtyard.mask
    se2, err2 = [], []
    for s in range(4):
        image, stderr = courtyard(effect, 64, sampler, 10 + s, noise=4)
        se2.append(np.mean(stderr[m] ** 2))
        err2.append(np.mean((image[m] - truth[m]) ** 2))
    assert 0.8 < np.mean(se2) / np.mean(err2) < 1.25, (np.mean(se2), np.mean(err2))


def test_a_point_does_not_depend_on_how_samples_are_split_over_lanes(mi, monkeypatch):
    """A sobol point is a function of (seed, pixel, sample index, draw): with 2^20 or 2^10
    lanes (16 or 1 lanes a pixel) the AO of a view is the same up to float rounding of the sums,
    and differs from another seed's."""
    from dsgen.render import estimate as module
    from dsgen.render.geometry import RenderScene
    from dsgen.render.integrators.ao import ao_radiance
    from dsgen.scene import recipe
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    scene = recipe.load(recipe.builtin_recipes()["temple"])
    rs = RenderScene(scene)
    view = sample_view(
        scene, 0, 0, ViewConfig(width=32, height=32), rs.probe, SurfaceSampler(scene)
    )
    radiance = ao_radiance(rs.mi_scene, 1.0, True)
    many = module.estimate(view.camera, rs.mi_scene, radiance, 48, 5)
    monkeypatch.setattr(module, "LANES", 1 << 10)
    one = module.estimate(view.camera, rs.mi_scene, radiance, 48, 5)
    np.testing.assert_allclose(one, many, atol=1e-6)
    assert not np.allclose(module.estimate(view.camera, rs.mi_scene, radiance, 48, 6), many)
