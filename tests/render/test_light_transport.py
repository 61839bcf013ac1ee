"""gi, do, ibl and the one Phong BRDF: closed forms, furnaces and Mitsuba's path tracer."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dsgen.camera import Camera, look_at
from dsgen.scene import envmaps
from dsgen.scene.model import Material, PointLight, Scene, SceneObject
from tests.helpers import box, floor_and_wall, ply_shapes, view_context


def random_dirs(rng, n, up=None):
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    if up is not None:
        v *= np.sign(v @ up)[:, None]
    return v


def material_of(mi, rdiff, rspec, rgloss, n):
    from dsgen.render.materials import SurfaceMaterial

    return SurfaceMaterial(
        mi.Color3f(*rdiff), mi.Color3f(*rspec), mi.Float(rgloss), mi.Color3f(0.0)
    )


def vec(mi, a):
    return mi.Vector3f(*(np.ascontiguousarray(a[:, i], np.float32) for i in range(3)))


@pytest.mark.parametrize("rgloss", [1.0, 10.0, 200.0])
def test_phong_is_reciprocal_and_loses_energy_in_a_white_furnace(mi, rgloss):
    from dsgen.render.shading import phong

    rng = np.random.default_rng(0)
    up = np.array([0.0, 0.0, 1.0])
    k = 1 << 18
    hit = material_of(mi, (0.4, 0.4, 0.4), (0.6, 0.6, 0.6), rgloss, k)
    n = mi.Vector3f(0, 0, 1)
    a, b = vec(mi, random_dirs(rng, k, up)), vec(mi, random_dirs(rng, k, up))
    fab, _ = phong(hit, n, a, b)
    fba, _ = phong(hit, n, b, a)
    np.testing.assert_allclose(np.array(fab), np.array(fba), rtol=1e-4, atol=1e-6)
    # Albedo for a few outgoing directions: integral of f cos over the hemisphere (uniform MC).
    for theta in (0.0, 0.6, 1.2):
        wo = np.array([np.sin(theta), 0.0, np.cos(theta)])
        wi = random_dirs(rng, k, up)
        f, _ = phong(hit, n, vec(mi, wi), vec(mi, np.tile(wo, (k, 1))))
        albedo = (np.array(f)[0] * wi[:, 2]).mean() * 2 * np.pi
        assert albedo <= 1.0 + 3e-3 and albedo > 0.35, (theta, albedo)


def test_phong_sampling_density_matches_its_pdf(mi):
    from dsgen.render.shading import phong_pdf, phong_sample

    k = 1 << 20
    hit = material_of(mi, (0.3, 0.3, 0.3), (0.5, 0.5, 0.5), 30.0, k)
    n = mi.Vector3f(0, 0, 1)
    wo = mi.Vector3f(0.5, 0.0, float(np.sqrt(0.75)))
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(0, k)
    wi = phong_sample(hit, n, wo, sampler.next_2d())
    # The pdf integrates to 1 over the hemisphere...
    rng = np.random.default_rng(1)
    u = vec(mi, random_dirs(rng, k, np.array([0, 0, 1.0])))
    assert abs(np.array(phong_pdf(hit, n, wo, u)).mean() * 2 * np.pi - 1) < 0.02
    # ...and E[g / pdf] over samples equals the uniform estimate of the integral of g.
    g = lambda d: np.maximum(np.array(d.z), 0) ** 3  # noqa: E731
    is_est = (g(wi) / np.maximum(np.array(phong_pdf(hit, n, wo, wi)), 1e-12)).mean()
    uni_est = g(u).mean() * 2 * np.pi
    assert abs(is_est / uni_est - 1) < 0.02, (is_est, uni_est)


def blocks(a, k=4):
    h, w = a.shape[:2]
    return a.reshape(h // k, k, w // k, k, -1).mean(axis=(1, 3))


@pytest.mark.heavy
def test_gi_is_mitsubas_second_bounce(mi, tmp_path):
    from dsgen.effects.gi import GIParams, make_renderer
    from dsgen.render.sensor import sensor_dict

    objects = [
        box((8, 1, 8), (0, -0.5, 0), "floor"),
        box((1.2, 1.2, 1.2), (-0.5, 0.6, 0), "crate"),
        box((8, 4, 1), (0, 2, -2), "wall"),
    ]
    colours = [(0.8, 0.8, 0.8), (0.9, 0.2, 0.1), (0.2, 0.5, 0.9)]
    mats = [Material(c, (0.0, 0.0, 0.0), 1.0) for c in colours]
    cam = Camera(look_at([1.5, 1.6, 3.0], [0, 0.5, 0]), 55.0, 48, 48)
    light = PointLight((1.0, 2.5, 1.0), (20.0, 20.0, 20.0))
    ctx = view_context(Scene("gi", "train", objects), cam, light, mats, spp=2048, seed=3)
    ours = ctx.attributes["Rdiff"] * make_renderer(GIParams(radius=1e4))(ctx).reference
    scene = mi.load_dict(
        {
            "type": "scene",
            **ply_shapes(tmp_path, objects, colours),
            "light": {
                "type": "point",
                "position": list(light.position),
                "intensity": {"type": "rgb", "value": list(light.intensity)},
            },
        }
    )
    sensor = mi.load_dict(sensor_dict(cam))

    def path(depth, seed):
        integ = mi.load_dict({"type": "path", "max_depth": depth})
        return np.array(mi.render(scene, sensor=sensor, integrator=integ, spp=2048, seed=seed))

    theirs = path(3, 1) - path(2, 2)
    assert abs(ours.mean() / theirs.mean() - 1) < 0.03, (ours.mean(), theirs.mean())
    rel = np.abs(blocks(ours) - blocks(theirs)) / (blocks(theirs) + 0.01)
    assert np.median(rel) < 0.05, np.median(rel)
    tiny = ctx.attributes["Rdiff"] * make_renderer(GIParams(radius=1e-4))(ctx).reference
    assert tiny.mean() < 1e-3 * ours.mean()  # no radius, no bounce


def constant_env(tmp_path, c) -> str:
    path = tmp_path / "constant.exr"
    envmaps.write_exr(path, np.broadcast_to(np.asarray(c, np.float32), (16, 32, 3)).copy())
    return str(path)


def test_do_under_a_constant_sky_is_c_times_ao(mi, tmp_path):
    from dsgen.effects import ao
    from dsgen.effects.do import DOParams, make_renderer

    cam = Camera(look_at([-1.0, 1.2, 1.5], [0.3, 0.2, 0.0]), 50.0, 24, 24)
    mats = [Material((0.5, 0.5, 0.5), (0, 0, 0), 1.0)] * 2
    ctx = view_context(floor_and_wall(0.5), cam, PointLight((0, 2, 0), (1, 1, 1)), mats, 2048)
    c = (0.5, 1.0, 2.0)
    do = make_renderer(DOParams(radius=1.0, envmap=constant_env(tmp_path, c)))(ctx).reference
    occlusion = ao.make_renderer(ao.AOParams(radius=1.0))(ctx).reference
    expected = np.asarray(c) * occlusion
    assert np.abs(do - expected).max() < 0.06 and abs((do - expected).mean()) < 0.005
    assert occlusion.min() < 0.8


def sphere_scene() -> Scene:
    s = trimesh.creation.icosphere(4, 1.0)
    return Scene("ball", "train", [SceneObject("ball", s.vertices, s.faces)])


def ibl_reference(mi, env_path, mat, spp, seed=0, width=32, sampler="sobol"):
    from dsgen.effects.ibl import IBLParams, make_renderer

    cam = Camera(look_at([0, 0.8, 3.2], [0, 0, 0]), 45.0, width, width)
    light = PointLight((0, 5, 0), (1, 1, 1))
    ctx = view_context(sphere_scene(), cam, light, [mat], spp, seed, sampler=sampler)
    return make_renderer(IBLParams(envmap=env_path))(ctx).reference, ctx, cam


def test_ibl_white_furnace_is_one(mi, tmp_path):
    white = Material((1.0, 1.0, 1.0), (0.0, 0.0, 0.0), 1.0)
    ref, ctx, _ = ibl_reference(mi, constant_env(tmp_path, (1, 1, 1)), white, 512)
    m = ctx.attributes["mask"][..., 0] > 0
    assert m.sum() > 200
    np.testing.assert_allclose(ref[m].mean(), 1.0, atol=5e-3)
    assert np.abs(ref[m] - 1).max() < 0.1


def smooth_sky(tmp_path) -> str:
    path = tmp_path / "smooth_sky.exr"
    envmaps.write_exr(path, envmaps.sky(64, sun_radiance=0.0))
    return str(path)


@pytest.mark.heavy
def test_ibl_diffuse_agrees_with_mitsuba_envmap_path_tracer(mi, tmp_path):
    from dsgen.render.sensor import sensor_dict

    rdiff = (0.8, 0.6, 0.4)
    env = smooth_sky(tmp_path)
    ours, ctx, cam = ibl_reference(mi, env, Material(rdiff, (0, 0, 0), 1.0), 1024, width=48)
    s = sphere_scene().objects[0]
    scene = mi.load_dict(
        {
            "type": "scene",
            **ply_shapes(tmp_path, [s], [rdiff]),
            "sky": {"type": "envmap", "filename": env},
        }
    )
    path = mi.load_dict({"type": "path", "max_depth": 2, "hide_emitters": True})
    theirs = np.array(
        mi.render(scene, sensor=mi.load_dict(sensor_dict(cam)), integrator=path, spp=1024, seed=1)
    )
    m = ctx.attributes["mask"][..., 0] > 0
    inner = m & np.roll(m, 1, 0) & np.roll(m, -1, 0) & np.roll(m, 1, 1) & np.roll(m, -1, 1)
    ratio = ours[inner].mean(0) / theirs[inner].mean(0)
    np.testing.assert_allclose(ratio, 1.0, atol=0.03)
    rel = np.abs(ours[inner] - theirs[inner]) / theirs[inner]
    assert np.median(rel) < 0.05


def test_ibl_glossy_sphere_converges_like_one_over_sqrt_spp_or_faster(mi, tmp_path):
    """White noise's error falls as 1 / sqrt(spp); the sobol sampler's faster (both lobes and
    the map keep its stratification)."""
    glossy = Material((0.2, 0.2, 0.2), (0.7, 0.7, 0.7), 60.0)
    env = smooth_sky(tmp_path)
    truth, ctx, _ = ibl_reference(mi, env, glossy, 4096, seed=99)
    m = ctx.attributes["mask"][..., 0] > 0
    err: dict = {}
    for sampler in ("independent", "sobol"):
        for spp in (16, 256):
            est, _, _ = ibl_reference(mi, env, glossy, spp, seed=7, sampler=sampler)
            err[sampler, spp] = np.sqrt(np.mean((est[m] - truth[m]) ** 2))
    # sqrt(16) = 4, less a little for the noise left in the 4096-spp truth.
    assert 3.0 < err["independent", 16] / err["independent", 256] < 4.6, err
    assert err["sobol", 16] / err["sobol", 256] > 6, err


@pytest.mark.heavy
def test_tables_read_as_packets_start_on_64_byte_boundaries_with_their_bits(mi):
    """`jit.floats` copies any numpy array, at any offset, to a 64-byte boundary bit for bit
    (denormals included) and keeps it alive; the map's texels and inverse-CDF tables and the
    pool's texels are made with it (numpy's 16-byte offset made ibl 1.5x slower)."""
    import gc

    from dsgen.render import jit
    from dsgen.render.environment import Environment
    from dsgen.render.materials import TexturePool

    def start(a):
        return np.from_dlpack(a).ctypes.data % 64

    bits = np.arange(1000, dtype=np.uint32).view(np.float32)  # denormals and zero
    for offset in range(0, 16):
        buffer = np.concatenate([np.zeros(offset, np.float32), bits])
        device = jit.floats(buffer[offset:])
        del buffer
        gc.collect()
        assert start(device) == 0
        np.testing.assert_array_equal(np.array(device).view(np.uint32), np.arange(1000))
    env = Environment(np.random.default_rng(0).random((8, 16, 3), np.float32))
    pool = TexturePool(np.random.default_rng(1).random((2, 4, 4, 3), np.float32))
    assert start(env.data) == start(env.marginal) == start(env.conditional) == 0
    assert start(pool.data) == 0


@pytest.mark.heavy
def test_environment_sampling_draws_pixels_by_their_pmf_and_reports_its_density(mi):
    """Inverting the row and column CDFs draws each map pixel with its probability (chi-square
    over 2 M draws of a coarse map), which bounds the radiance a bilinear lookup inside it can
    read (no sun fringe at the floor's rate: do's fireflies); the density `sample` returns and
    `eval_pdf`'s of the same direction are its pixel's solid-angle density, and the radiance at
    the drawn point is `eval_pdf`'s."""
    import drjit as dr

    from dsgen.render.environment import Environment

    rng = np.random.default_rng(1)
    image = rng.gamma(0.5, 1.0, (8, 16, 3)).astype(np.float32)
    image[2, 5] = 400.0  # a sun
    env = Environment(image)
    pmf = np.array(env.pmf, np.float64)
    n = len(pmf)
    # The 3 x 3 pixels around the sun can all read it bilinearly: each is drawn as often per
    # solid angle as the sun's own pixel (from its own texel, at the floor's rate: fireflies).
    per_solid_angle = pmf.reshape(8, 16) / np.sin((np.arange(8) + 0.5) / 8 * np.pi)[:, None]
    around = per_solid_angle[1:4, 4:7]
    np.testing.assert_allclose(around, per_solid_angle[2, 5], rtol=1e-6)
    draws = 1 << 21
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(0, draws)
    d, pdf, uv = env.sample(sampler.next_2d(), mi.Bool(True))
    le = env.lookup(uv)
    counts = np.zeros(n)
    u = np.mod(np.arctan2(np.array(d.x), -np.array(d.z)) / (2 * np.pi), 1.0)
    v = np.arccos(np.clip(np.array(d.y), -1, 1)) / np.pi
    j = np.minimum((u * 16).astype(int), 15)
    i = np.minimum((v * 8).astype(int), 7)
    np.add.at(counts, i * 16 + j, 1)
    expected = pmf * draws
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < n + 6 * np.sqrt(2 * n), chi2  # about n degrees of freedom
    # The density of a direction is its pixel's pmf * W H / (2 pi^2 sin theta), in numpy
    # from the direction alone, for `sample`'s draws and for `eval_pdf` (which reads the pmf
    # from the bilinear lookup's texels); a direction that float rounding puts on the
    # neighbour's side of a pixel edge may get the neighbour's.
    le_d, pdf_d = env.eval_pdf(d, mi.Bool(True))
    sin_theta = np.hypot(np.array(d.x), np.array(d.z))
    expected_pdf = pmf[i * 16 + j] * 16 * 8 / (2 * np.pi**2 * sin_theta)
    on_edge = np.minimum(np.abs(u * 16 - np.round(u * 16)), np.abs(v * 8 - np.round(v * 8))) < 1e-4
    for density in (np.array(pdf), np.array(pdf_d)):
        differs = ~np.isclose(density, expected_pdf, rtol=1e-4)
        assert differs.sum() < 1e-4 * draws and on_edge[differs].all(), differs.sum()
    np.testing.assert_allclose(np.array(le_d), np.array(le), rtol=2e-3, atol=1e-3)
    assert dr.width(d) == draws
