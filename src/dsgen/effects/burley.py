"""Sub-surface scattering reference (paper Sec. 5, SSS) in screen space, pure numpy.

At every visible pixel i the reference is, per colour channel,

    SSS_i = sum_j R_i(|P_i - P_j|) A_j L_j

over the visible pixels j of the same object, with the Christensen-Burley (2015) normalised
diffusion profile R(r) = (exp(-r/d) + exp(-r/(3d))) / (8 pi d r) and A_j the area pixel j covers.

Choices and limits:
- d is that of the receiving pixel i: d_i = Rscatt_i / s(Rdiff_i), so an albedo texture changes
  how far light spreads into a pixel, not out of it, and each receiver's kernel integrates to 1.
- The self term (j = i) replaces the singular R(0) by the profile's energy over a disk of the
  pixel's own area: profile_cdf(sqrt(A_i / pi), d_i).
- The window is square, one size per image, capped at `max_radius_px`; the energy of the
  profile beyond it is lost (objects darken where d is large on screen), as is the energy that
  falls outside the object's visible pixels (borders, silhouettes, occluded parts).
- Neighbours are point-sampled at pixel centres, which underestimates the near field of the 1/r
  singularity: a lit fronto-parallel plane keeps 94-96 % of L for d = 0.25-0.5 pixel footprints,
  97 % at 1, 98 % at 2; on oblique surfaces the disk self term partly offsets this.
"""

from __future__ import annotations

from typing import overload

import numpy as np

MIN_COS = 0.05
"""Lower clamp of cos(theta) in `pixel_area`, so grazing pixels do not get unbounded areas."""
TINY = np.float32(1e-20)
"""Smallest mean free path and distance, metres: keeps divisions finite (d = 0 is no scattering)."""


def profile(r: np.ndarray, d: np.ndarray | float) -> np.ndarray:
    """Christensen-Burley R(r) for r > 0 (1/m^2); r and d in metres, broadcast together."""
    return (np.exp(-r / d) + np.exp(-r / (3 * d))) / (8 * np.pi * d * r)


@overload
def profile_cdf(r: float, d: float) -> float: ...
@overload
def profile_cdf(r: np.ndarray, d: np.ndarray | float) -> np.ndarray: ...
def profile_cdf(r: np.ndarray | float, d: np.ndarray | float) -> np.ndarray | float:
    """Fraction of the profile's energy within radius r (closed form of 2 pi int_0^r R(t) t dt)."""
    return 1 - (np.exp(-r / d) + 3 * np.exp(-r / (3 * d))) / 4


@overload
def scale(albedo: float) -> float: ...
@overload
def scale(albedo: np.ndarray) -> np.ndarray: ...
def scale(albedo: np.ndarray | float) -> np.ndarray | float:
    """Christensen-Burley s(A) = d / l for the searchlight configuration, albedo A in [0, 1]."""
    return 1.85 - albedo + 7 * np.abs(albedo - 0.8) ** 3


def radius_for_energy(energy: float, d: np.ndarray | float) -> np.ndarray | float:
    """The radius r_max with profile_cdf(r_max, d) = energy, 0 < energy < 1 (metres, like d)."""
    if not 0 < energy < 1:
        raise ValueError(f"energy must lie in (0, 1), got {energy}")
    lo, hi = 0.0, 3 * np.log(1 / (1 - energy)) + 3
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if profile_cdf(mid, 1.0) < energy else (lo, mid)
    return hi * d


def pixel_area(Ps: np.ndarray, Ns: np.ndarray, f_px: float) -> np.ndarray:
    """(H, W) surface area in m^2 covered by each pixel: Ds^3 / (|Ps| f^2 cos(theta)).

    Ps, Ns: (H, W, 3) camera-space positions and unit normals; f_px the focal length in pixels.
    A pixel's solid angle is cos^3(alpha) / f^2 with cos(alpha) = Ds / |Ps|; times |Ps|^2 over
    cos(theta) = |Ns . Ps| / |Ps| (clamped below at MIN_COS) it is the area. 0 where Ps = 0.
    """
    norm = np.linalg.norm(Ps, axis=-1)
    safe = np.where(norm > 0, norm, 1)
    cos = np.maximum(np.abs(np.sum(Ns * Ps, axis=-1)) / safe, MIN_COS)
    return np.where(norm > 0, Ps[..., 2] ** 3 / (safe * f_px**2 * cos), 0)


def mean_free_d(Rdiff: np.ndarray, Rscatt: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 profile parameter d = Rscatt / s(Rdiff), at least TINY (metres)."""
    return np.maximum(Rscatt / scale(Rdiff), TINY).astype(np.float32)


def kernel_radius_px(
    Ds: np.ndarray, d: np.ndarray, valid: np.ndarray, f_px: float, energy: float, max_radius_px: int
) -> int:
    """Window radius in pixels: the largest screen size of r_max(energy, max_c d) over `valid`."""
    if not valid.any():
        return 0
    r_max = radius_for_energy(energy, d[valid].max(axis=-1))
    needed = r_max * f_px / np.maximum(Ds[valid], TINY)
    return int(min(max_radius_px, np.ceil(needed.max())))


def scatter(
    Ps: np.ndarray,
    Ns: np.ndarray,
    L: np.ndarray,
    Rdiff: np.ndarray,
    Rscatt: np.ndarray,
    obj: np.ndarray,
    mask: np.ndarray,
    f_px: float,
    max_radius_px: int = 16,
    energy: float = 0.99,
) -> np.ndarray:
    """(H, W, 3) float32 SSS reference; background (mask False or obj < 0) outputs 0.

    Ps, Ns: (H, W, 3) camera space (OpenCV: x right, y down, z forward; Ds = Ps[..., 2] > 0 on
    surfaces), metres and unit normals; L: (H, W, 3) direct radiance incl. albedo; Rdiff: (H, W, 3)
    albedo in [0, 1]; Rscatt: (H, W, 3) mean free path, metres; obj: (H, W) int object index;
    mask: (H, W) bool visibility; f_px: focal length in pixels. Background values are ignored.
    """
    valid = mask & (obj >= 0)
    Ps, Ns, L, Rdiff, Rscatt = (
        np.where(valid[..., None], x, 0).astype(np.float32) for x in (Ps, Ns, L, Rdiff, Rscatt)
    )
    d = mean_free_d(Rdiff, Rscatt)
    A = pixel_area(Ps, Ns, f_px).astype(np.float32)
    R = kernel_radius_px(Ps[..., 2], d, valid, f_px, energy, max_radius_px)
    out = profile_cdf(np.sqrt(A / np.pi)[..., None], d) * L
    out += _neighbours(Ps, L * A[..., None], d, np.where(valid, obj, -1), R)
    return np.where(valid[..., None], out, 0).astype(np.float32)


def _neighbours(Ps: np.ndarray, LA: np.ndarray, d: np.ndarray, obj: np.ndarray, R: int):
    """(H, W, 3) sum over offsets 0 < max(|dy|, |dx|) <= R of R_i(r) A_j L_j, same object only.

    Inputs float32 and 0 off the objects; planes channel-first, padded by R; obj -1 (background,
    padding) never matches a receiver. R_i(r) = t (1 + t^2) / (8 pi d_i r), t = exp(-r / (3 d_i)).
    """
    H, W = obj.shape
    pad = ((0, 0), (R, R), (R, R))
    P = np.moveaxis(Ps, -1, 0)
    Ppad = np.pad(P, pad)
    LApad = np.pad(np.moveaxis(LA, -1, 0), pad)
    objpad = np.pad(obj, R, constant_values=-1)
    receiver = np.where(obj >= 0, obj, -2)
    dch = np.moveaxis(d, -1, 0)
    a3 = -1 / (3 * dch)
    acc = np.zeros((3, H, W), np.float32)
    r = np.empty((H, W), np.float32)
    tmp = np.empty((H, W), np.float32)
    t = np.empty((3, H, W), np.float32)
    w = np.empty((3, H, W), np.float32)
    for dy in range(-R, R + 1):
        for dx in range(-R, R + 1):
            if dy == 0 and dx == 0:
                continue
            rows, cols = slice(R + dy, R + dy + H), slice(R + dx, R + dx + W)
            np.subtract(P[0], Ppad[0, rows, cols], out=r)
            np.multiply(r, r, out=r)
            for k in (1, 2):
                np.subtract(P[k], Ppad[k, rows, cols], out=tmp)
                np.multiply(tmp, tmp, out=tmp)
                np.add(r, tmp, out=r)
            np.sqrt(r, out=r)
            np.maximum(r, TINY, out=r)
            np.equal(receiver, objpad[rows, cols], out=tmp, casting="unsafe")
            np.divide(tmp, r, out=tmp)
            np.multiply(a3, r, out=t)
            np.exp(t, out=t)
            np.multiply(LApad[:, rows, cols], tmp, out=w)
            np.multiply(w, t, out=w)
            np.multiply(t, t, out=t)
            np.add(t, 1, out=t)
            np.multiply(w, t, out=w)
            np.add(acc, w, out=acc)
    return np.moveaxis(acc / (8 * np.pi * dch), 0, -1)
