"""The dsgen_ao integrator against closed forms, its convergence rate and Mitsuba's path tracer."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from dsgen.camera import Camera, look_at
from tests.helpers import floor_and_wall, open_plane, ply_shapes


def ao_closed_form(d: float, radius: float, weighting: str) -> float:
    """AO of a floor point at distance d from an infinite wall, occluders within `radius`.

    Occluded directions are those with w_x > a = d / radius. Cosine-weighted directions project to
    a uniform disk (Malley), so the occluded share is a disk segment's area over pi; uniform
    directions cover a hemisphere cap of area pi (1 - a) out of 2 pi.
    """
    a = min(d / radius, 1.0)
    if weighting == "cosine":
        return 1 - (np.arccos(a) - a * np.sqrt(1 - a * a)) / np.pi
    return 1 - (1 - a) / 2


def integrator(mi, radius=1.0, weighting="cosine"):
    return mi.load_dict({"type": "dsgen_ao", "radius": radius, "weighting": weighting})


def ao_at_origin(mi, scene, integ, lanes: int, seed: int = 0) -> np.ndarray:
    """`lanes` one-sample AO estimates at the floor point (0, 0, 0), from straight above."""
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, lanes)
    ray = mi.Ray3f(mi.Point3f(0, 1, 0), mi.Vector3f(0, -1, 0))
    value, _, _ = integ.sample(scene, sampler, ray)
    return np.array(value.x)


@pytest.fixture(scope="module")
def render_scene(mi):
    from dsgen.render.geometry import RenderScene

    return {d: RenderScene(floor_and_wall(d)).mi_scene for d in (0.25, 0.5, 0.9, 1.5)}


@pytest.mark.parametrize("weighting", ["cosine", "uniform"])
@pytest.mark.parametrize("d", [0.25, 0.5, 0.9, 1.5])
def test_floor_next_to_wall_matches_closed_form(mi, render_scene, d, weighting):
    lanes = 1 << 18
    est = ao_at_origin(mi, render_scene[d], integrator(mi, 1.0, weighting), lanes)
    expected = ao_closed_form(d, 1.0, weighting)
    sigma = np.sqrt(max(expected * (1 - expected), 1e-12) / lanes)
    assert abs(est.mean() - expected) < 4 * sigma + 1e-7, (est.mean(), expected)
    if d > 1.0:
        assert np.all(est == 1.0)  # the wall is out of reach: exactly unoccluded


def ao_reference(
    scene, cam: Camera, spp: int, seed: int = 0, sampler: str = "sobol", **params
) -> np.ndarray:
    """The AO effect's reference for one camera, as `dsgen render` computes it."""
    from dsgen.effects.ao import AOParams, make_renderer
    from dsgen.effects.base import ViewContext
    from dsgen.render.geometry import RenderScene

    view = SimpleNamespace(camera=cam, seed=seed)
    rng = np.random.default_rng(0)
    ctx = ViewContext(RenderScene(scene), view, None, {}, spp, rng, sampler)
    return make_renderer(AOParams(**params))(ctx).reference[..., 0]


def test_open_plane_is_exactly_one(mi):
    cam = Camera(look_at([0, 2, 3], [0, 0, 0]), 50.0, 32, 32)
    assert np.all(ao_reference(open_plane(), cam, 16) == 1.0)


def test_radius_limits_occlusion(mi, render_scene):
    """With a radius shorter than the distance to the wall nothing occludes; longer, it does."""
    near = ao_at_origin(mi, render_scene[0.5], integrator(mi, 0.45), 4096)
    far = ao_at_origin(mi, render_scene[0.5], integrator(mi, 5.0), 4096)
    assert np.all(near == 1.0)
    assert far.mean() < ao_closed_form(0.5, 5.0, "cosine") + 0.03


@pytest.mark.parametrize("sampler", ["independent", "sobol"])
def test_error_falls_like_one_over_sqrt_spp_or_faster(mi, sampler):
    """Per-pixel RMSE against the closed form at each pixel centre, at 4 and 64 spp: the ratio
    is sqrt(16) = 4 for white noise, more than 8 for the sobol sampler (a 2D net converges
    faster than 1 / sqrt(spp)), whose mean at 1024 spp is the closed form's too."""
    d_wall, height, n = 1.2, 3.0, 48
    # Straight down at the floor; image columns run along +x, towards the wall.
    cam = Camera(look_at([0, height, 0], [0, 0, 0], up=(0, 0, -1)), 40.0, n, n)
    col = np.arange(n) + 0.5
    x = (col - cam.K[0, 2]) / cam.K[0, 0] * height
    expected = np.array([ao_closed_form(d_wall - xi, 1.0, "cosine") for xi in x])[None, :]
    rmse = {}
    for spp in (4, 64):
        img = ao_reference(floor_and_wall(d_wall), cam, spp, seed=7, sampler=sampler)
        rmse[spp] = np.sqrt(np.mean((img - expected) ** 2))
    if sampler == "independent":
        assert 3.5 < rmse[4] / rmse[64] < 4.5, rmse
    else:
        assert rmse[4] / rmse[64] > 8, rmse
    mean = ao_reference(floor_and_wall(d_wall), cam, 1024, sampler=sampler)
    assert abs(np.mean(mean - expected)) < 2e-3


def test_reference_is_deterministic_and_seeded(mi):
    cam = Camera(look_at([-1, 1.5, 1], [0.5, 0, 0]), 50.0, 24, 24)
    a = ao_reference(floor_and_wall(0.5), cam, 8, seed=3)
    assert np.array_equal(a, ao_reference(floor_and_wall(0.5), cam, 8, seed=3))
    assert not np.array_equal(a, ao_reference(floor_and_wall(0.5), cam, 8, seed=4))


def test_agrees_with_mitsuba_path_tracer_under_white_sky(mi, tmp_path):
    """Cosine AO with unbounded radius = radiance of a white diffuse surface lit by a uniform sky
    of radiance 1 (one bounce): Mitsuba's `path` integrator with max_depth 2 computes that."""
    from dsgen.render.sensor import sensor_dict

    scene_objects = floor_and_wall(0.4).objects
    shapes = ply_shapes(tmp_path, scene_objects, [1.0] * len(scene_objects))
    scene = mi.load_dict(
        {
            "type": "scene",
            **shapes,
            "sky": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
        }
    )
    cam = Camera(look_at([-1.5, 1.5, 1.0], [0.2, 0.3, 0.0]), 50.0, 32, 32)
    spp = 512
    sensor = mi.load_dict(sensor_dict(cam))
    ours = np.array(
        mi.render(scene, sensor=sensor, integrator=integrator(mi, 1e4), spp=spp, seed=1)
    )[..., 0]
    path = mi.load_dict({"type": "path", "max_depth": 2, "hide_emitters": True})
    theirs = np.array(mi.render(scene, sensor=sensor, integrator=path, spp=spp, seed=2))
    theirs = theirs.mean(-1)
    diff = ours - theirs
    # Both are unbiased estimates of the same value: the mean difference is noise only.
    sigma = np.sqrt(2 * 0.25 / spp / diff.size)
    assert abs(diff.mean()) < 5 * sigma + 2e-3, diff.mean()
    assert np.sqrt(np.mean(diff**2)) < 0.06
    assert ours.min() < 0.8  # the test sees real occlusion, not just open sky


@pytest.mark.heavy
def test_a_1024_spp_512px_reference_needs_no_more_memory_than_64_spp(tmp_path):
    """Each lane loops over its samples and writes only their sum (`estimate`), so the peak
    memory of a reference does not grow with spp: a 1024-spp 512 x 512 AO reference, in its own
    process, peaks within 10 % (plus 64 MiB) of a 64-spp one."""
    import subprocess
    import sys

    code = """
import resource, sys
from dsgen import backend
backend.variant()
from dsgen.camera import Camera, look_at
from dsgen.effects.ao import AOParams, make_renderer
from tests.helpers import floor_and_wall, view_context
from dsgen.scene.model import Material, PointLight
scene = floor_and_wall(0.5)
cam = Camera(look_at([-1, 1.5, 1], [0.5, 0, 0]), 50.0, 512, 512)
grey = [Material((0.5, 0.5, 0.5), (0, 0, 0), 1.0)] * 2
ctx = view_context(scene, cam, PointLight((0, 3, 0), (1, 1, 1)), grey, int(sys.argv[1]))
make_renderer(AOParams())(ctx)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""
    peak = {}
    for spp in (64, 1024):
        done = subprocess.run([sys.executable, "-c", code, str(spp)], capture_output=True,
                              text=True, timeout=600, cwd=Path(__file__).parents[2])  # fmt: skip
        assert done.returncode == 0, done.stderr
        peak[spp] = int(done.stdout.split()[-1])  # KiB
    assert peak[1024] <= 1.1 * peak[64] + 64 * 1024, peak
