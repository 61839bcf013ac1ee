"""Anti-aliasing: flat regions keep their value, edge pixels get their analytic coverage."""

from __future__ import annotations

import numpy as np
import trimesh

from dsgen.camera import Camera, look_at
from dsgen.effects.aa import AAParams, make_renderer
from dsgen.scene.model import Material, PointLight, Scene, SceneObject
from tests.helpers import view_context


def clipped_area(corners: np.ndarray, n: np.ndarray, c: float) -> float:
    """Area of the polygon `corners` (K, 2) inside the half-plane n . x < c (Sutherland-Hodgman)."""
    out = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        da, db = n @ a - c, n @ b - c
        if da < 0:
            out.append(a)
        if da * db < 0:
            out.append(a + (b - a) * da / (da - db))
    if len(out) < 3:
        return 0.0
    p = np.array(out)
    return 0.5 * abs(np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1)))


def test_flat_regions_stay_and_an_edge_gets_its_coverage(mi):
    z, theta, c = 4.0, np.radians(23.0), 0.13
    n = np.array([np.cos(theta), np.sin(theta)])
    plate = trimesh.creation.box((40, 40, 0.01))
    plate.apply_translation([c - 20, 0, 0])  # edge on x = c before the turn
    plate.apply_transform(trimesh.transformations.rotation_matrix(theta, [0, 0, 1]))
    plate.apply_translation([0, 0, -z])  # facing the camera; the light is far behind it
    scene = Scene("plate", "train", [SceneObject("plate", plate.vertices, plate.faces)])
    cam = Camera(look_at([0, 0, 0], [0, 0, -1]), 30.0, 32, 32)
    light = PointLight((0, 0, 5000.0), (5e7, 5e7, 5e7))  # almost parallel: L is nearly flat
    mat = Material((0.8, 0.8, 0.8), (0.0, 0.0, 0.0), 1.0)
    ctx = view_context(scene, cam, light, [mat], spp=1)
    ref = make_renderer(AAParams(factor=8))(ctx).reference[..., 0]
    L = ctx.attributes["L"][..., 0]
    flat = L.max()
    assert np.ptp(L[L > 0]) < 1e-3 * flat

    # The plate's edge in pixels: world (x, y) = ((u - cx) z / f, -(v - cy) z / f).
    K = cam.K
    coverage = np.zeros((32, 32))
    for row in range(32):
        for col in range(32):
            px = np.array([[col, row], [col + 1, row], [col + 1, row + 1], [col, row + 1]], float)
            world = np.stack(
                [(px[:, 0] - K[0, 2]) * z / K[0, 0], -(px[:, 1] - K[1, 2]) * z / K[1, 1]], 1
            )
            area = clipped_area(world, n, c) / (z / K[0, 0]) ** 2  # back to pixel units
            coverage[row, col] = area
    inside, outside = coverage > 1 - 1e-9, coverage < 1e-9
    edge = ~inside & ~outside
    assert edge.sum() > 20 and inside.sum() > 200
    np.testing.assert_allclose(ref[inside], L[inside], rtol=1e-5)  # constant regions unchanged
    err = ref[edge] / flat - coverage[edge]
    # An 8x8 grid counts area in steps of 1/64; along a slanted edge it errs by ~1/16 at most.
    assert np.abs(err).mean() < 0.02 and np.abs(err).max() < 0.07, (
        np.abs(err).mean(),
        np.abs(err).max(),
    )
    assert np.all(ref[outside] == 0)
    # The inputs stay aliased: L is either the plate's value or 0 at edge pixels.
    assert set(np.unique(np.round(L[edge] / flat, 3))) <= {0.0, 1.0}
