"""The screen-space Christensen-Burley SSS reference against closed forms and flat planes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from dsgen.effects import burley

ALBEDO = 0.8


def plane(H: int, W: int, f: float, z0: float, tilt_deg: float = 0.0, corners: bool = False):
    """Ps, Ns of the plane through (0, 0, z0) tilted about the x axis, seen by a pinhole camera.

    Pixel (row, col) looks along ((col + 0.5 - W/2) / f, (row + 0.5 - H/2) / f, 1); the normal
    (0, sin, -cos) faces the camera. corners=True gives the (H + 1, W + 1) pixel corners instead.
    """
    th = np.radians(tilt_deg)
    n = np.array([0.0, np.sin(th), -np.cos(th)])
    row, col = np.mgrid[0 : H + 1, 0 : W + 1] if corners else np.mgrid[0:H, 0:W] + 0.5
    ray = np.stack([(col - W / 2) / f, (row - H / 2) / f, np.ones_like(col)], -1)
    Ps = ray * (z0 * n[2] / (ray @ n))[..., None]
    return Ps, np.broadcast_to(n, Ps.shape).copy()


def buffers(Ps: np.ndarray, d: np.ndarray | float, L: np.ndarray | float = 1.0):
    """L, Rdiff, Rscatt, obj, mask of one object with albedo ALBEDO and profile parameter d."""
    H, W = Ps.shape[:2]
    full = np.ones((H, W, 3), np.float32)
    Rscatt = full * np.float32(burley.scale(ALBEDO)) * np.asarray(d, np.float32)
    obj = np.zeros((H, W), np.int64)
    return full * np.asarray(L, np.float32), full * ALBEDO, Rscatt, obj, np.ones((H, W), bool)


def border_distance(Ps: np.ndarray) -> np.ndarray:
    """(H, W) 3D distance from each pixel's point to the nearest point of the image border."""
    edge = np.concatenate([Ps[0], Ps[-1], Ps[:, 0], Ps[:, -1]])
    return np.linalg.norm(Ps[:, :, None] - edge[None, None], axis=-1).min(axis=-1)


def interior_error(f: float, d_px: float, tilt_deg: float, H: int, W: int, max_radius_px: int):
    """Relative errors of a uniformly lit plane's SSS (L = 1) further than r_max from the border."""
    z0 = 1.0
    d = d_px * z0 / f
    Ps, Ns = plane(H, W, f, z0, tilt_deg)
    L, Rdiff, Rscatt, obj, mask = buffers(Ps, d)
    dv = burley.mean_free_d(Rdiff, Rscatt)
    R = burley.kernel_radius_px(Ps[..., 2], dv, mask, f, 0.99, max_radius_px)
    assert R < max_radius_px, "the kernel must not be capped here"
    out = burley.scatter(Ps, Ns, L, Rdiff, Rscatt, obj, mask, f, max_radius_px)
    inner = border_distance(Ps) > burley.radius_for_energy(0.99, d)
    assert inner.sum() > 100
    return out[inner] - 1


@pytest.mark.parametrize("d", [1e-3, 0.02, 0.5])
def test_profile_is_normalised_and_cdf_matches(d):
    def ring(r):
        return 2 * np.pi * r * burley.profile(np.float64(r), d)

    total, _ = quad(ring, 0, np.inf)
    assert total == pytest.approx(1, abs=1e-6)
    for r in (0.1 * d, d, 5 * d, 20 * d):
        assert burley.profile_cdf(r, d) == pytest.approx(quad(ring, 0, r)[0], rel=1e-6)


def test_radius_for_energy_and_scale():
    for energy in (0.5, 0.9, 0.99):
        r = burley.radius_for_energy(energy, 0.003)
        assert burley.profile_cdf(r, 0.003) == pytest.approx(energy, abs=1e-9)
    assert burley.scale(np.array([0.0, 0.8, 1.0])) == pytest.approx([1.85 + 7 * 0.512, 1.05, 0.906])
    with pytest.raises(ValueError):
        burley.radius_for_energy(1.0, 1.0)


@pytest.mark.parametrize("tilt_deg", [0.0, 60.0])
def test_pixel_area_matches_footprints(tilt_deg):
    H, W, f = 24, 32, 40.0
    Ps, Ns = plane(H, W, f, 2.0, tilt_deg)
    C, _ = plane(H, W, f, 2.0, tilt_deg, corners=True)
    diag1, diag2 = C[1:, 1:] - C[:-1, :-1], C[1:, :-1] - C[:-1, 1:]
    quads = 0.5 * np.linalg.norm(np.cross(diag1, diag2), axis=-1)
    assert burley.pixel_area(Ps, Ns, f) == pytest.approx(quads, rel=5e-3)
    if tilt_deg == 0:
        assert burley.pixel_area(Ps, Ns, f) == pytest.approx((2.0 / f) ** 2, rel=1e-12)


def test_flat_plane_keeps_its_radiance_and_refines():
    coarse = interior_error(50.0, 1.0, 0.0, 48, 48, 16)
    fine = interior_error(100.0, 2.0, 0.0, 80, 80, 32)
    assert np.abs(fine).max() < 0.025
    assert np.abs(coarse).max() < 0.035
    assert np.abs(fine).max() < 0.8 * np.abs(coarse).max()
    assert np.ptp(fine) < 1e-4


def test_oblique_plane_keeps_its_radiance():
    err = interior_error(200.0, 2.0, 60.0, 64, 112, 40)
    assert np.abs(err).max() < 0.03


def test_longer_mean_free_path_spreads_further():
    H = W = 41
    f = 40.0
    Ps, Ns = plane(H, W, f, 1.0)
    d = np.array([3.0, 2.0, 1.0]) / f
    L = np.zeros((H, W, 3))
    L[H // 2, W // 2] = 1.0
    L, Rdiff, Rscatt, obj, mask = buffers(Ps, d, L)
    out = burley.scatter(Ps, Ns, L, Rdiff, Rscatt, obj, mask, f, max_radius_px=20)
    line = out[H // 2, W // 2 :]
    spread = (line >= 0.01 * line[0]).sum(axis=0)
    assert spread[0] > spread[1] > spread[2]
    assert (out >= 0).all()


def test_no_light_crosses_objects():
    H, W, f = 32, 48, 40.0
    Ps, Ns = plane(H, W, f, 1.0)
    L, Rdiff, Rscatt, obj, mask = buffers(Ps, 2.0 / f)
    obj[:, W // 2 :] = 1
    L[:, W // 2 :] = 0
    out = burley.scatter(Ps, Ns, L, Rdiff, Rscatt, obj, mask, f)
    assert (out[:, W // 2 :] == 0).all()
    assert (out[:, : W // 2] > 0.3).all()


def test_background_is_zero_and_types():
    H, W, f = 20, 30, 30.0
    Ps, Ns = plane(H, W, f, 1.0)
    L, Rdiff, Rscatt, obj, mask = buffers(Ps, 1.0 / f)
    obj[:, :5] = -1
    mask[15:] = False
    for buf in (Ps, Ns, L, Rdiff, Rscatt):
        buf[15:] = np.nan
        buf[:, :5] = np.nan
    out = burley.scatter(Ps, Ns, L, Rdiff, Rscatt, obj, mask, f)
    assert out.shape == (H, W, 3) and out.dtype == np.float32
    assert (out[15:] == 0).all() and (out[:, :5] == 0).all()
    assert np.isfinite(out).all() and (out[:15, 5:] > 0).all()


def test_no_scattering_returns_the_light():
    H, W, f = 16, 16, 30.0
    Ps, Ns = plane(H, W, f, 1.0)
    L, Rdiff, Rscatt, obj, mask = buffers(Ps, 0.0, np.linspace(0, 1, H * W * 3).reshape(H, W, 3))
    out = burley.scatter(Ps, Ns, L, Rdiff, Rscatt, obj, mask, f)
    assert out == pytest.approx(L, rel=1e-6)
