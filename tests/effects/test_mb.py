"""Motion blur: static surfaces stay L, streaks have the length and direction of F."""

from __future__ import annotations

import numpy as np
import pytest

from dsgen.camera import Camera, look_at
from dsgen.effects.base import Range
from dsgen.effects.mb import MBParams, make_renderer
from dsgen.scene.model import Material, PointLight, Scene
from tests.helpers import box, view_context

WHITE = Material((0.9, 0.9, 0.9), (0.0, 0.0, 0.0), 1.0)


def looking_down_z(width=64) -> Camera:
    return Camera(look_at([0, 0, 0], [0, 0, -1]), 40.0, width, width)


def test_static_surfaces_equal_l_and_movers_restore(mi):
    """With the light at the eye, a mover's shadow hides behind it: every pixel that no mover
    ever covers sees exactly its mid-shutter direct light."""
    pool = np.random.default_rng(1).random((1, 8, 8, 3)).astype(np.float32)
    textured = Material((1.0, 1.0, 1.0), (0.2, 0.2, 0.2), 30.0, texture=0, tile=0.5)
    wall = box((40, 40, 0.5), (0, 0, -6.25), "wall")
    crate = box((0.6, 0.6, 0.6), (0, 0, -3.0), "crate")
    scene = Scene("mb", "train", [wall, crate])
    ctx = view_context(
        scene,
        looking_down_z(),
        PointLight((0, 0, 0), (60, 60, 60)),
        [textured, textured],
        spp=64,
        pool=pool,
    )
    params = MBParams(length=Range(10, 10), movers="crate", times=16)
    out = make_renderer(params)(ctx)
    F = out.attributes["F"]
    crate_px = ctx.attributes["object"] == 1
    # Pixels within the streak's reach of the crate may be covered at some time.
    reach = int(np.ceil(F[..., 1].max())) + 1
    near = np.zeros_like(crate_px)
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            near |= np.roll(np.roll(crate_px, dy, 0), dx, 1)
    static = ~near
    assert static.sum() > 1000
    np.testing.assert_allclose(
        out.reference[static], ctx.attributes["L"][static], rtol=1e-4, atol=1e-6
    )
    assert np.all(F[~crate_px] == 0) and np.all(F[crate_px][:, 1] > 0)
    # The scene is back at rest: the G-buffer renders as before.
    again = view_context(
        scene,
        looking_down_z(),
        PointLight((0, 0, 0), (60, 60, 60)),
        [textured, textured],
        spp=1,
        pool=pool,
    )
    np.testing.assert_array_equal(again.attributes["Ps"], ctx.attributes["Ps"])


@pytest.mark.heavy
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_streak_has_the_length_and_direction_of_f(mi, seed):
    """A small square moving by D smears into square * segment: along F its variance grows by
    |F|^2 / 12 (a uniform segment), across F it does not grow."""
    z = 4.0
    square = box((0.12, 0.12, 0.01), (0, 0, -z - 0.005), "square")
    ctx = view_context(
        Scene("sq", "train", [square]),
        looking_down_z(),
        PointLight((0, 0, 0), (400, 400, 400)),
        [WHITE],
        spp=512,
        seed=seed,
    )
    out = make_renderer(MBParams(moving=Range(1, 1), length=Range(14, 14), times=64))(ctx)
    F = out.attributes["F"][ctx.attributes["object"] == 0]
    angle, length = float(np.median(F[:, 0])), float(np.median(F[:, 1]))
    assert 0 <= F[:, 0].min() and F[:, 0].max() < np.pi and F[:, 1].min() >= 0
    np.testing.assert_allclose(length, 14.0, rtol=0.01)  # the square is at its median depth
    along = np.array([np.cos(angle), np.sin(angle)])
    across = np.array([-along[1], along[0]])

    def spread(img, axis):
        w = img[..., 0] / img[..., 0].sum()
        y, x = np.mgrid[0:64, 0:64] + 0.5
        t = x * axis[0] + y * axis[1]
        return (w * t**2).sum() - (w * t).sum() ** 2

    sharp = ctx.attributes["L"]
    grown_along = spread(out.reference, along) - spread(sharp, along)
    measured = np.sqrt(12 * grown_along)
    assert abs(measured - length) < 0.1 * length, (measured, length)
    # Across F only the point-sampled square's own outline wobbles as it slides.
    assert abs(spread(out.reference, across) - spread(sharp, across)) < 0.05 * grown_along


@pytest.mark.parametrize("moving", [Range(-0.5, 0.5), Range(0.2, 1.5), Range(-2, 3)])
def test_a_moving_share_outside_0_1_is_refused(moving):
    with pytest.raises(ValueError, match="moving must be a share in"):
        MBParams(moving=moving)
