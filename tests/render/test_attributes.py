"""Attribute pass: exact values on analytic scenes, invariants, agreement with Mitsuba."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dsgen.camera import Camera, look_at, project
from dsgen.scene.model import Material, PointLight, Scene, SceneObject
from dsgen.scene.recipe import builtin_recipes
from tests.helpers import box, floor_and_wall

GREY = Material((0.5, 0.5, 0.5), (0.0, 0.0, 0.0), 1.0)


def attributes_of(scene: Scene, camera: Camera, light: PointLight, materials=None, pool=None):
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool

    rs = RenderScene(scene)
    mats = materials or [GREY] * len(scene.objects)
    table = MaterialTable(
        mats, rs.origins, TexturePool(np.zeros((0, 1, 1, 3), np.float32) if pool is None else pool)
    )
    return render_attributes(rs, camera, light, table)


def sphere_scene() -> Scene:
    s = trimesh.creation.icosphere(4, 1.0)
    s.apply_translation([0, 1, 0])
    return Scene(
        "sphere",
        "train",
        [box((20, 1, 20), (0, -0.5, 0), "floor"), SceneObject("ball", s.vertices, s.faces)],
    )


def check_invariants(a: dict, camera: Camera) -> None:
    """Every geometric invariant of the attribute conventions, on one rendered view."""
    m = a["mask"][..., 0] > 0
    assert m.any()
    Ps, Ns, Nw, Cw = a["Ps"][m], a["Ns"][m], a["Nw"][m], a["Cw"][m]
    rows, cols = np.nonzero(m)
    # Ps projects through K to its own pixel centre.
    uv = project(camera.K, Ps.astype(np.float64))
    np.testing.assert_allclose(uv[:, 0], cols + 0.5, atol=2e-3)
    np.testing.assert_allclose(uv[:, 1], rows + 0.5, atol=2e-3)
    np.testing.assert_allclose(np.linalg.norm(Ns, axis=1), 1, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(Nw, axis=1), 1, atol=1e-5)
    np.testing.assert_allclose(Ns, Nw @ camera.rotation, atol=1e-5)
    np.testing.assert_array_equal(a["Ds"][..., 0], a["Ps"][..., 2])
    assert np.all(a["Ds"][m] > 0)
    world = Ps @ camera.rotation.T + camera.origin
    to_cam = camera.origin - world
    np.testing.assert_allclose(
        Cw, to_cam / np.linalg.norm(to_cam, axis=1, keepdims=True), atol=1e-4
    )
    assert np.all(np.sum(Ns * Ps, axis=1) < 0)  # normals face the camera
    assert np.array_equal(a["object"] >= 0, m)
    for name, v in a.items():
        if name not in ("mask", "object"):
            assert np.all(v[~m] == 0), name  # background carries no values, only mask = 0
    assert set(np.unique(a["mask"])) <= {0.0, 1.0}


def test_plane_facing_camera_has_constant_depth(mi):
    """Looking straight down from height 2 at the floor: Ds = 2, Ns = (0, 0, -1) everywhere."""
    cam = Camera(look_at([0, 2, 0], [0, 0, 0], up=(0, 0, -1)), 50.0, 32, 24)
    a = attributes_of(floor_and_wall(50.0), cam, PointLight((0, 5, 0), (1, 1, 1)))
    assert np.all(a["mask"] == 1)
    np.testing.assert_allclose(a["Ds"], 2.0, atol=1e-5)
    np.testing.assert_allclose(a["Ns"], np.broadcast_to([0, 0, -1], a["Ns"].shape), atol=1e-6)
    np.testing.assert_allclose(a["Nw"], np.broadcast_to([0, 1, 0], a["Nw"].shape), atol=1e-6)
    check_invariants(a, cam)


def test_image_axes_follow_opencv(mi):
    """A camera at z = 5 looking along -z with +y up: world +x is image right, +y is image up."""
    scene = Scene("backdrop", "train", [box((40, 40, 1), (0, 0, -2.5), "wall")])
    cam = Camera(look_at([0, 1, 5], [0, 1, 0]), 60.0, 33, 33)
    a = attributes_of(scene, cam, PointLight((0, 5, 5), (1, 1, 1)))
    assert np.all(a["mask"] == 1)
    world = a["Ps"] @ cam.rotation.T + cam.origin
    assert world[16, 32, 0] > 0.5 > -0.5 > world[16, 0, 0]  # right column is +x
    assert world[0, 16, 1] > 1.5 > 0.5 > world[32, 16, 1]  # top row is +y
    np.testing.assert_allclose(world[..., 2], -2.0, atol=1e-5)
    np.testing.assert_allclose(a["Ds"], 7.0, atol=1e-4)


def test_sphere_normals_point_away_from_centre(mi):
    cam = Camera(look_at([0, 1.5, 4], [0, 1, 0]), 40.0, 48, 48)
    a = attributes_of(sphere_scene(), cam, PointLight((3, 5, 5), (30, 30, 30)))
    m = a["mask"][..., 0] > 0
    world = a["Ps"][m] @ cam.rotation.T + cam.origin
    on_ball = np.abs(np.linalg.norm(world - [0, 1, 0], axis=1) - 1) < 0.01
    radial = (world - [0, 1, 0])[on_ball]
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    cos = np.sum(radial * a["Nw"][m][on_ball], axis=1)
    assert on_ball.sum() > 200 and cos.min() > 0.99  # flat facets of a level-4 icosphere
    check_invariants(a, cam)


def test_direct_light_matches_phong_closed_form(mi):
    """Floor under a point light: L = (Rdiff/pi + Rspec (n+2)/(2pi) cos^n(r, wo)) I cos / d^2."""
    cam = Camera(look_at([0, 2, 0], [0, 0, 0], up=(0, 0, -1)), 50.0, 16, 16)
    mat = Material((0.6, 0.4, 0.2), (0.3, 0.3, 0.3), 8.0)
    light = PointLight((0.3, 1.5, -0.2), (10.0, 20.0, 30.0))
    a = attributes_of(floor_and_wall(50.0), cam, light, [mat, mat])
    p = a["Ps"].reshape(-1, 3) @ cam.rotation.T + cam.origin
    n = np.array([0, 1, 0])
    to_l = np.array(light.position) - p
    d2 = np.sum(to_l**2, 1, keepdims=True)
    wi = to_l / np.sqrt(d2)
    wo = a["Cw"].reshape(-1, 3)
    cos = wi @ n
    r = 2 * cos[:, None] * n - wi
    spec = np.maximum(np.sum(r * wo, 1), 0) ** 8 * (8 + 2) / (2 * np.pi)
    f = np.array(mat.rdiff) / np.pi + np.array(mat.rspec) * spec[:, None]
    expected = f * np.array(light.intensity) * (cos / d2[:, 0])[:, None]
    np.testing.assert_allclose(a["L"].reshape(-1, 3), expected, rtol=2e-4)
    np.testing.assert_allclose(
        a["Ldiff"].reshape(-1, 3),
        np.array(mat.rdiff) / np.pi * np.array(light.intensity) * (cos / d2[:, 0])[:, None],
        rtol=2e-4,
    )


def test_hard_shadow_behind_occluder(mi):
    """A light straight above a box: the floor right next to it is lit, under its shadow is not."""
    scene = Scene(
        "shadow",
        "train",
        [box((20, 1, 20), (0, -0.5, 0), "floor"), box((1, 0.2, 1), (0, 1.0, 0), "roof")],
    )
    cam = Camera(look_at([0, 0.5, 3], [0, 0, 0]), 50.0, 64, 64)
    a = attributes_of(scene, cam, PointLight((0, 3, 0), (10, 10, 10)), [GREY, GREY])
    m = a["mask"][..., 0] > 0
    world = a["Ps"][m] @ cam.rotation.T + cam.origin
    on_floor = np.abs(world[:, 1]) < 1e-3
    # Shadow footprint of the 1 m roof (y 0.9..1.1) from a light at y = 3: |x|, |z| < 0.5 * 3/2.1.
    inside = on_floor & (np.abs(world[:, 0]) < 0.6) & (np.abs(world[:, 2]) < 0.6)
    outside = on_floor & ((np.abs(world[:, 0]) > 0.8) | (np.abs(world[:, 2]) > 0.8))
    L = a["L"][m].sum(1)
    assert inside.sum() > 20 and outside.sum() > 20
    assert np.all(L[inside] == 0) and np.all(L[outside] > 0)


def bilinear_repeat(tex: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Reference bilinear lookup with wrap-around: u along columns, v along rows, in [0, 1)."""
    h, w = tex.shape
    x, y = u * w - 0.5, v * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0

    def at(r, c):
        return tex[r % h, c % w]

    top = at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx
    bottom = at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bottom * fy


def test_texture_is_box_mapped(mi):
    """Seen from above, the floor's texture repeats once per `tile` metres along world x and z,
    each colour channel its own (the pool's second layer, whose channels all differ)."""
    tex = np.array([[1.0, 0.5], [0.25, 0.0]], np.float32)
    channels = np.stack([tex, np.roll(tex, 1), 1 - tex], axis=-1)
    pool = np.stack([np.zeros_like(channels), channels])
    mat = Material((1.0, 1.0, 1.0), (0, 0, 0), 1.0, texture=1, tile=0.5)
    cam = Camera(look_at([0, 2, 0], [0, 0, 0], up=(0, 0, -1)), 50.0, 64, 64)
    scene = floor_and_wall(50.0)
    a = attributes_of(scene, cam, PointLight((0, 3, 0), (1, 1, 1)), [mat, GREY], pool)
    p = a["Ps"].reshape(-1, 3) @ cam.rotation.T + cam.origin
    origin = scene.objects[0].vertices.min(0)  # box mapping starts at the object's bbox minimum
    u, v = ((p[:, 0] - origin[0]) / 0.5) % 1, ((p[:, 2] - origin[2]) / 0.5) % 1
    for c in range(3):
        expected = bilinear_repeat(channels[..., c], u, v)
        np.testing.assert_allclose(a["Rdiff"][..., c].ravel(), expected, atol=2e-3)
        assert np.ptp(expected) > 0.9  # the view spans several periods of the texture


def test_positions_and_mask_agree_with_mitsuba_aov_at_pixel_centres(mi):
    """Mitsuba's own sensor + aov integrator, sampling pixel centres, sees what our rays see."""
    from dsgen.render.geometry import RenderScene
    from dsgen.render.sensor import sensor_dict

    scene = sphere_scene()
    cam = Camera(look_at([2.5, 1.8, 3.0], [0, 0.8, 0]), 50.0, 40, 30)
    a = attributes_of(scene, cam, PointLight((0, 5, 0), (1, 1, 1)))
    centre = {"type": "stratified", "jitter": False, "sample_count": 1}
    sensor = mi.load_dict(sensor_dict(cam, centre))
    integ = mi.load_dict({"type": "aov", "aovs": "p:position,n:sh_normal"})
    img = np.array(mi.render(RenderScene(scene).mi_scene, sensor=sensor, integrator=integ, spp=1))
    p_mi, n_mi = img[..., 0:3], img[..., 3:6]  # aov channels in the order asked for
    m = a["mask"][..., 0] > 0
    hit_mi = np.any(p_mi != 0, axis=-1)
    np.testing.assert_array_equal(m, hit_mi)
    world = a["Ps"] @ cam.rotation.T + cam.origin
    np.testing.assert_allclose(world[m], p_mi[m], atol=1e-3)
    np.testing.assert_allclose(a["Nw"][m], n_mi[m], atol=1e-5)  # closed meshes face outwards


@pytest.mark.parametrize("seed", [0, 1])
def test_invariants_on_sampled_views_of_floor_wall(mi, seed):
    from dsgen.render.geometry import RenderScene
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    scene = floor_and_wall(1.0)
    rs = RenderScene(scene)
    cfg = ViewConfig(width=32, height=32, min_coverage=0.9)
    view = sample_view(scene, 3, seed, cfg, rs.probe, SurfaceSampler(scene))
    a = attributes_of(scene, view.camera, view.light, view.materials)
    check_invariants(a, view.camera)


@pytest.mark.heavy
@pytest.mark.parametrize("name", sorted(builtin_recipes()))
def test_invariants_on_every_built_in_scene(mi, name):
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.scene import recipe, textures
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    scene = recipe.load(recipe.builtin_recipes()[name])
    rs = RenderScene(scene)
    pool = textures.procedural_pool(4, size=32)
    cfg = ViewConfig(width=24, height=24, textures=len(pool))
    view = sample_view(scene, 0, 0, cfg, rs.probe, SurfaceSampler(scene))
    a = render_attributes(
        rs, view.camera, view.light, MaterialTable(view.materials, rs.origins, TexturePool(pool))
    )
    assert a["mask"].mean() >= cfg.min_coverage
    check_invariants(a, view.camera)
    rdiff_plus_rspec = a["Rdiff"] + a["Rspec"]
    assert rdiff_plus_rspec.max() <= 1.0 + 1e-6  # energy conserving, textures included
