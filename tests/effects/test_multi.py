"""Multi: with a closed aperture it is L + ambient * Rdiff * AO at every pixel."""

from __future__ import annotations

import numpy as np

from dsgen.camera import Camera, look_at
from dsgen.effects import ao, multi
from dsgen.effects.base import Range
from dsgen.scene.model import Material, PointLight
from tests.helpers import floor_and_wall, view_context


def test_closed_aperture_gives_the_ao_shaded_image(mi):
    cam = Camera(look_at([-1.0, 1.2, 1.5], [0.3, 0.2, 0.0]), 50.0, 24, 24)
    mats = [
        Material((0.8, 0.5, 0.3), (0.1, 0.1, 0.1), 20.0),
        Material((0.3, 0.6, 0.9), (0, 0, 0), 1),
    ]
    ctx = view_context(
        floor_and_wall(0.6), cam, PointLight((-0.5, 2.0, 1.0), (8, 8, 8)), mats, 1024
    )
    params = multi.MultiParams(coc=Range(0, 0), focus="2.0", ambient=Range(0.3, 0.3))
    out = multi.make_renderer(params)(ctx)
    assert out.params["aperture_radius"] == 0 and out.params["ambient"] == 0.3
    occlusion = ao.make_renderer(ao.AOParams(radius=1.0))(ctx).reference  # 1024 spp as well
    a = ctx.attributes
    expected = a["L"] + 0.3 * a["Rdiff"] * occlusion
    err = out.reference - expected
    # Two independent 1024-spp AO estimates: per-pixel sigma <= 0.3 * 0.9 * 0.5 / 32 * sqrt(2).
    assert np.abs(err).max() < 5 * 0.006 and abs(err.mean()) < 0.002
    assert occlusion.min() < 0.8  # the corner is really occluded
