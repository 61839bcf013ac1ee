"""Depth of field: the focal plane stays sharp, blur radii follow Dfocal*B, Mitsuba agrees."""

from __future__ import annotations

import numpy as np
import pytest

from dsgen.camera import Camera, look_at
from dsgen.effects.base import Range
from dsgen.effects.dof import DoFParams, make_renderer
from dsgen.scene.model import Material, PointLight, Scene
from tests.helpers import box, ply_shapes, view_context

WHITE = Material((0.9, 0.9, 0.9), (0.0, 0.0, 0.0), 1.0)
BLACK = Material((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0)


def wall_scene(z: float) -> Scene:
    """A wall facing the camera at the origin, its front face at camera depth z (looking -z)."""
    return Scene("wall", "train", [box((40, 40, 0.5), (0, 0, -z - 0.25), "wall")])


def looking_down_z(width=48, fov=40.0) -> Camera:
    return Camera(look_at([0, 0, 0], [0, 0, -1]), fov, width, width)


def test_plane_at_the_focus_distance_is_as_sharp_as_the_pinhole_image(mi):
    """Every lens ray of a pixel meets the pinhole ray on the focal plane: diffuse shading there
    is the same for all of them, so the reference equals L."""
    pool = np.random.default_rng(0).random((1, 8, 8, 3)).astype(np.float32)
    mat = Material((1.0, 1.0, 1.0), (0.0, 0.0, 0.0), 1.0, texture=0, tile=0.3)
    ctx = view_context(
        wall_scene(3.0),
        looking_down_z(),
        PointLight((0, 0, 0), (20, 20, 20)),
        [mat],
        spp=16,
        pool=pool,
    )
    out = make_renderer(DoFParams(coc=Range(12, 12), focus="3.0"))(ctx)
    assert out.params["aperture_radius"] > 0.05  # a wide-open lens
    np.testing.assert_allclose(out.reference, ctx.attributes["L"], rtol=2e-3, atol=1e-5)
    assert np.ptp(ctx.attributes["L"]) > 0.1  # the texture gives it detail to lose
    np.testing.assert_allclose(out.attributes["DfocalB"], 0.0, atol=1e-5)


@pytest.mark.parametrize("z, F, B", [(6.0, 3.0, 8.0), (2.0, 4.0, 6.0)])
def test_blur_radius_of_a_small_square_is_what_dfocal_b_predicts(mi, z, F, B):
    """A small lit square before a black wall blurs into (square * disk of radius |Dfocal*B|):
    its per-axis variance grows by r^2 / 4, the variance of a uniform disk."""
    half = 0.02 * z  # about 2 px across at 64 px width
    square = box((2 * half, 2 * half, 0.01), (0, 0, -z - 0.005), "square")  # front at depth z
    backdrop = box((200, 200, 0.5), (0, 0, -40), "backdrop")
    scene = Scene("square", "train", [square, backdrop])
    cam = looking_down_z(width=64, fov=40.0)
    light = PointLight((0, 0, 0), (50 * z * z,) * 3)
    ctx = view_context(scene, cam, light, [WHITE, BLACK], spp=1024)
    out = make_renderer(DoFParams(coc=Range(B, B), focus=str(F)))(ctx)
    predicted = abs(out.attributes["DfocalB"][32, 32, 0])
    np.testing.assert_allclose(predicted, B * abs(1 - F / z), rtol=1e-4)

    def variance(img):
        w = img[..., 0] / img[..., 0].sum()
        y, x = np.mgrid[0:64, 0:64] + 0.5
        mx, my = (w * x).sum(), (w * y).sum()
        return 0.5 * ((w * (x - mx) ** 2).sum() + (w * (y - my) ** 2).sum())

    measured = 2 * np.sqrt(variance(out.reference) - variance(ctx.attributes["L"]))
    print(f"blur radius measured {measured:.3f} px, predicted {predicted:.3f} px")
    assert abs(measured - predicted) < 0.1 * predicted, (measured, predicted)


def test_agrees_with_mitsuba_thinlens_and_direct_on_a_diffuse_scene(mi, tmp_path):
    from dsgen.render.sensor import sensor_dict

    objects = [
        box((20, 1, 20), (0, -0.5, 0), "floor"),
        box((0.8, 0.8, 0.8), (-0.6, 0.4, 0.0), "crate"),
        box((0.5, 1.6, 0.5), (0.9, 0.8, -1.5), "pillar"),
        box((20, 8, 1), (0, 4, -4), "wall"),
    ]
    colours = [(0.7, 0.6, 0.5), (0.2, 0.8, 0.3), (0.9, 0.2, 0.2), (0.4, 0.5, 0.9)]
    materials = [Material(c, (0.0, 0.0, 0.0), 1.0) for c in colours]
    cam = Camera(look_at([0.3, 1.2, 3.0], [0, 0.5, 0]), 50.0, 48, 48)
    light = PointLight((1.5, 3.0, 2.0), (30.0, 30.0, 30.0))
    spp = 1024
    ctx = view_context(Scene("dof", "train", objects), cam, light, materials, spp, seed=5)
    out = make_renderer(DoFParams(coc=Range(6, 6), focus="2.4"))(ctx)
    R, F = out.params["aperture_radius"], out.params["focus_distance"]

    shapes = ply_shapes(tmp_path, objects, colours)
    scene = mi.load_dict(
        {
            "type": "scene",
            **shapes,
            "light": {
                "type": "point",
                "position": list(light.position),
                "intensity": {"type": "rgb", "value": list(light.intensity)},
            },
        }
    )
    sensor = sensor_dict(cam)
    sensor.update({"type": "thinlens", "aperture_radius": R, "focus_distance": F})
    theirs = np.array(
        mi.render(
            scene,
            sensor=mi.load_dict(sensor),
            integrator=mi.load_dict({"type": "direct"}),
            spp=spp,
            seed=1,
        )
    )
    ours = out.reference
    assert abs(ours.mean() / theirs.mean() - 1) < 0.02, (ours.mean(), theirs.mean())

    # Per 4x4 block, away from pixel-footprint differences (ours: pixel centres; theirs: areas).
    def blocks(a):
        return a.reshape(12, 4, 12, 4, 3).mean(axis=(1, 3))

    rel = np.abs(blocks(ours) - blocks(theirs)) / (blocks(theirs) + 0.02)
    print(
        f"mean ratio {ours.mean() / theirs.mean():.4f}, blocks {np.median(rel):.4f} {rel.max():.4f}"
    )
    assert np.median(rel) < 0.03 and rel.max() < 0.15, (np.median(rel), rel.max())
