"""View sampling and cameras: determinism from (seed, scene, index), conventions, materials."""

from __future__ import annotations

import numpy as np
import pytest

from dsgen.camera import Camera, look_at, project
from dsgen.seeds import view_rng
from dsgen.views import SurfaceSampler, ViewConfig, sample_material, sample_view
from tests.helpers import floor_and_wall


class FakeProbe:
    """A probe with fixed answers, recording the cameras and lights it was asked about."""

    def __init__(self, views=(), lit=1.0):
        self.views, self.lit_share, self.cameras, self.lights = list(views), lit, [], []

    def view(self, camera):
        self.cameras.append(camera)
        return self.views.pop(0) if self.views else (1.0, 0.0)

    def lit(self, camera, position):
        self.lights.append(position)
        return self.lit_share(position) if callable(self.lit_share) else self.lit_share


always_fine = FakeProbe()


def test_look_at_is_opencv_and_right_handed():
    m = look_at([0, 0, 0], [0, 0, -1])
    np.testing.assert_allclose(m[:3, 0], [1, 0, 0])  # x right
    np.testing.assert_allclose(m[:3, 1], [0, -1, 0])  # y down
    np.testing.assert_allclose(m[:3, 2], [0, 0, -1])  # z forward
    assert np.isclose(np.linalg.det(m[:3, :3]), 1.0)
    with pytest.raises(ValueError, match="parallel to the view direction"):
        look_at([0, 0, 0], [0, 5, 0])


def test_pixel_centre_rays_project_back_to_their_pixels(mi):
    from dsgen.render.film import pixel_centre_rays

    rng = np.random.default_rng(3)
    for _ in range(5):
        cam = Camera(look_at(rng.normal(size=3), rng.normal(size=3)), rng.uniform(20, 100), 37, 23)
        ray = pixel_centre_rays(cam)
        d = np.stack([np.array(ray.d.x), np.array(ray.d.y), np.array(ray.d.z)], 1)
        np.testing.assert_allclose(np.array(ray.o.x), cam.origin[0], rtol=1e-6)
        Ps = (d * rng.uniform(0.5, 50, (len(d), 1))) @ cam.rotation  # world dir -> camera space
        uv = project(cam.K, Ps)
        col, row = np.meshgrid(np.arange(37) + 0.5, np.arange(23) + 0.5)
        np.testing.assert_allclose(uv, np.stack([col.ravel(), row.ravel()], 1), atol=2e-4)
        # The horizontal field of view spans the image width.
        edge = np.array([np.tan(np.radians(cam.fov_deg) / 2), 0, 1])
        np.testing.assert_allclose(project(cam.K, edge)[0], 37)


def test_views_are_a_function_of_seed_scene_and_index():
    scene = floor_and_wall(1.0)
    targets = SurfaceSampler(scene)
    cfg = ViewConfig(width=16, height=16, textures=4)
    a = sample_view(scene, 7, 0, cfg, always_fine, targets)
    b = sample_view(scene, 7, 0, cfg, always_fine, targets)
    np.testing.assert_array_equal(a.camera.to_world, b.camera.to_world)
    assert a.materials == b.materials and a.light == b.light and a.seed == b.seed
    c = sample_view(scene, 8, 0, cfg, always_fine, targets)
    d = sample_view(scene, 7, 1, cfg, always_fine, targets)
    assert not np.array_equal(a.camera.to_world, c.camera.to_world)
    assert not np.array_equal(a.camera.to_world, d.camera.to_world)


def test_rejected_views_are_retried_and_counted():
    scene = floor_and_wall(1.0)
    picky = FakeProbe(views=[(0.1, 0.0), (0.9, 0.5), (0.3, 0.0)])
    view = sample_view(scene, 0, 0, ViewConfig(), picky, SurfaceSampler(scene))
    assert view.tries >= 4 and len(picky.cameras) == 4  # low coverage, back faces, low again
    blind = FakeProbe(views=[(0.0, 0.0)] * 5)
    with pytest.raises(RuntimeError, match="no view with coverage >= 0.6 in 5 tries"):
        sample_view(scene, 0, 0, ViewConfig(max_tries=5), blind, SurfaceSampler(scene))


def test_lights_are_resampled_until_they_reach_the_view():
    scene = floor_and_wall(1.0)
    dark_first = FakeProbe(lit=lambda p: 0.5 if len(dark_first.lights) >= 3 else 0.0)
    view = sample_view(scene, 0, 0, ViewConfig(), dark_first, SurfaceSampler(scene))
    assert len(dark_first.lights) == 3 and view.light.position == dark_first.lights[-1]
    never = FakeProbe(lit=lambda p: 0.2 * (p[0] + 200) / 400)  # largest x lights the most
    view = sample_view(scene, 0, 0, ViewConfig(light_tries=6), never, SurfaceSampler(scene))
    assert len(never.lights) == 6
    assert view.light.position[0] == max(p[0] for p in never.lights)


def test_cameras_look_at_the_scene_from_inside_its_box():
    scene = floor_and_wall(1.0)
    targets = SurfaceSampler(scene)
    for i in range(20):
        v = sample_view(scene, i, 0, ViewConfig(), always_fine, targets)
        lo, hi = scene.bounds
        assert np.all(v.camera.origin >= lo) and np.all(v.camera.origin <= hi)
        assert v.camera.fov_deg == 50.0


class RecordingTargets(SurfaceSampler):
    """The scene's surface sampler, keeping every point it gave out."""

    def __init__(self, scene):
        super().__init__(scene)
        self.given = []

    def sample(self, rng):
        self.given.append(super().sample(rng))
        return self.given[-1]


def test_cameras_look_at_a_surface_point_through_the_image_centre():
    """Where a sampled camera looks: its last sampled surface point is in front of it on the
    optical axis, projects to the principal point, lies on a face of one of the scene's boxes,
    and the view is never steeper than the sampler allows."""
    scene = floor_and_wall(1.0)
    for i in range(20):
        targets = RecordingTargets(scene)
        v = sample_view(scene, i, 0, ViewConfig(), always_fine, targets)
        target = targets.given[-1]
        to_world = v.camera.to_world
        Ps = to_world[:3, :3].T @ (target - to_world[:3, 3])
        assert Ps[2] > 0.5 and np.allclose(Ps[:2], 0, atol=1e-9 * Ps[2])
        centre = project(v.camera.K, Ps)
        assert np.allclose(centre, [v.camera.width / 2, v.camera.height / 2])
        boxes = [(o.vertices.min(0), o.vertices.max(0)) for o in scene.objects]
        assert any(
            np.all((lo - 1e-9 <= target) & (target <= hi + 1e-9))
            and np.any(np.isclose(target, lo) | np.isclose(target, hi))
            for lo, hi in boxes
        ), target
        assert abs(to_world[1, 2]) <= 0.95 + 1e-12  # the axis's vertical component


def test_sampled_materials_conserve_energy():
    rng = view_rng(0, "x", 0)
    cfg = ViewConfig(textures=10, texture_prob=0.5)
    mats = [sample_material(rng, cfg) for _ in range(500)]
    total = np.array([np.add(m.rdiff, m.rspec) for m in mats])
    assert total.max() <= 1.0 and min(m.rgloss for m in mats) >= 1
    textured = np.mean([m.texture >= 0 for m in mats])
    assert 0.4 < textured < 0.6 and max(m.texture for m in mats) < 10
    assert all(min(m.rscatt) > 0 for m in mats)


def test_the_ray_probe_keeps_a_cameras_cast_until_the_geometry_moves(mi):
    """One probe asked about many lights for one camera (it casts once) answers as a fresh
    probe does for each; once `displaced` moves the wall out of the light's way, the same
    camera's answer is the moved scene's."""
    from dsgen.render.geometry import RayProbe, RenderScene

    rs = RenderScene(floor_and_wall(1.0))
    camera = Camera(look_at([0, 3, 0], [0, 0, 0], up=(0, 0, -1)), 60.0, 64, 64)
    behind_wall, in_front = (3.0, 1.0, 0.0), (-1.0, 2.0, 0.0)
    kept = [rs.probe.lit(camera, p) for p in (behind_wall, in_front, behind_wall)]
    fresh = [RayProbe(rs.mi_scene).lit(camera, p) for p in (behind_wall, in_front, behind_wall)]
    assert kept == fresh and kept[0] < 0.01 and kept[1] > 0.9
    assert rs.probe.view(camera) == RayProbe(rs.mi_scene).view(camera)
    with rs.displaced() as move:
        move({1: np.array([10.0, 0.0, 0.0])})
        moved = rs.probe.lit(camera, behind_wall)
        assert moved > 0.9 and moved == RayProbe(rs.mi_scene).lit(camera, behind_wall)
    assert rs.probe.lit(camera, behind_wall) == kept[0]
