"""Camera-space normals from a depth image that is quantised and noisy (RGB-D sensors).

Per pixel, a plane is fitted by least squares to the inverse depth over square windows (1 / z is
affine in the image-plane coordinates on a plane, and the noise is in z alone, so the fit stays
unbiased however noisy), from summed-area tables, so a window costs the same at any size.
Sizes are tried largest first, up to `window_m` metres across at the pixel's depth (the same
surface patch at any resolution; larger where the noise needs it); at each, the window centred
on the pixel, else one with the pixel at a corner. A pixel takes the largest size whose window
lies on a plane within the noise: its residual at most `NOISE_FACTOR` times the frame's noise
floor (measured from the data: the median residual of 5 x 5 windows per depth, at least the
quantisation's). A window over a depth edge or a crease spreads more, so a pixel
beside one takes a smaller or one-sided window: edges and creases stay sharp and depths are
never mixed across them. Where the floor shows sensor noise beyond the quantisation, normals
are then averaged over `smooth_m` metres among neighbours of like normal and depth (a bilateral
step, which keeps creases). Invalid depth (0) is never read.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

SCALES = (1, 2, 3, 5, 8, 12, 18, 27)
"""Window radii tried, in pixels (a radius r window is 2r + 1 across)."""
NOISE_FACTOR = 6.0
"""How far a window's off-plane spread may exceed the noise floor and still count as a plane."""
FLOOR_RADIUS = 2
"""The windows (5 x 5) whose median spread per depth bin measures the frame's noise floor."""
DEPTH_BIN = 1.15
"""Depth bins of the noise floor: ratios of this size."""
TARGET_DEG = 0.5
"""The noise error a window may leave: where `window_m` is too small to average the noise
floor down to it, windows grow (still only where they fit a plane: never over an edge)."""
LIKE_NORMAL = 0.9
"""Neighbours averaged by the bilateral step: cosine to the pixel's normal at least this."""
SMOOTH_MAX_PX = 8


def estimate(
    P: np.ndarray,
    valid: np.ndarray,
    focal: float,
    quantum: float = 0.0,
    window_m: float = 0.05,
    smooth_m: float = 0.08,
    edge: float = 0.05,
) -> np.ndarray:
    """(H, W, 3) float64 unit normals facing the camera of the (H, W, 3) camera-space points `P`
    (metres, OpenCV axes) where `valid`, 0 elsewhere. `focal`: pixels per unit image plane
    (fx); `quantum`: the depth step in metres (1 / depth_scale for 16-bit depth, 0 for float);
    `edge`: the relative depth step the bilateral step never averages across."""
    h, w = valid.shape
    ys, xs = np.nonzero(valid)
    if len(ys) == 0:
        return np.zeros((h, w, 3))
    z = P[ys, xs, 2]
    fits = _Fits(_table(P, valid), ys, xs, h, w)
    everyone, r = np.arange(len(ys)), FLOOR_RADIUS
    spread2 = np.min(  # the best of the centred and corner windows: creases do not count
        [fits.at(r, dy, dx, everyone).residual for dy, dx in ((0, 0), *corners(r))], 0
    )
    floor = NoiseFloor(spread2, z, quantum)
    floor_z = floor(z)
    largest = np.maximum(window_m * focal / z, _noise_radius(floor_z, z, focal))
    n = _fit(fits, floor, largest)
    n = -n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)  # faces the camera
    out = np.zeros((h, w, 3))
    out[ys, xs] = n
    if np.median(floor_z * z**4) > NOISE_FACTOR * (quantum**2 / 12) and smooth_m > 0:
        out = bilateral(out, P[..., 2] * valid, focal, smooth_m, edge)
        out = np.where(
            (np.sum(out * np.where(valid[..., None], P, 0), -1) > 0)[..., None], -out, out
        )
    return out


def _table(P: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H + 1, W + 1, 10) summed-area table over the valid pixels of [1, u, v, uu, uv, vv, s,
    us, vs, ss]: u, v the image-plane coordinates x / z, y / z and s = 1 / z, the inverse depth,
    which is affine in (u, v) on a plane: n . X = d gives s = (n . (u, v, 1)) / d."""
    h, w = valid.shape
    z = np.where(valid, P[..., 2], 1.0)
    u, v, s = P[..., 0] / z, P[..., 1] / z, 1.0 / z
    one = valid.astype(np.float64)
    terms = [one, u, v, u * u, u * v, v * v, s, u * s, v * s, s * s]
    stack = np.stack([np.where(valid, t, 0.0) for t in terms], -1)
    table = np.zeros((h + 1, w + 1, len(terms)))
    table[1:, 1:] = stack.cumsum(0).cumsum(1)
    return table


class Windows(NamedTuple):
    """Plane fits of K windows."""

    coef: np.ndarray
    """(K, 3) (a, b, c) of s = a u + b v + c."""
    residual: np.ndarray
    """(K,) residual variance of s (inf where no plane can be fitted)."""
    points: np.ndarray
    """(K,) valid points."""
    far_z: np.ndarray
    """(K,) the far depth: the inverse depth's mean less two deviations."""


class _Fits:
    """Least-squares fits of the inverse depth s = a u + b v + c over square windows around the
    valid pixels (ys, xs). Depth noise is noise in s only, so the fit stays unbiased when the
    noise exceeds the window's extent (a principal-axis fit then turns toward the rays)."""

    def __init__(self, table: np.ndarray, ys: np.ndarray, xs: np.ndarray, h: int, w: int):
        self.table, self.ys, self.xs, self.h, self.w = table, ys, xs, h, w

    def at(self, r: int, dy: int, dx: int, idx: np.ndarray) -> Windows:
        """The fits of the radius-r windows centred (dy, dx) away from pixels `idx`, clipped
        to the image."""
        cy, cx = self.ys[idx] + dy, self.xs[idx] + dx
        y0, y1 = np.clip(cy - r, 0, self.h), np.clip(cy + r + 1, 0, self.h)
        x0, x1 = np.clip(cx - r, 0, self.w), np.clip(cx + r + 1, 0, self.w)
        t = self.table
        n, u, v, uu, uv, vv, s, us, vs, ss = np.moveaxis(
            t[y1, x1] - t[y0, x1] - t[y1, x0] + t[y0, x0], -1, 0
        )
        m = np.maximum(n, 1)
        mu, mv, ms = u / m, v / m, s / m
        cuu, cvv, cuv = uu / m - mu * mu, vv / m - mv * mv, uv / m - mu * mv
        cus, cvs, css = us / m - mu * ms, vs / m - mv * ms, ss / m - ms * ms
        det = cuu * cvv - cuv**2
        solvable = (n >= 3) & (det > 1e-6 * (cuu + cvv) ** 2)  # not all on a line
        det = np.where(solvable, det, 1.0)
        a, b = (cvv * cus - cuv * cvs) / det, (cuu * cvs - cuv * cus) / det
        coef = np.stack([a, b, ms - a * mu - b * mv], -1)
        sse = n * (css - a * cus - b * cvs)
        residual = np.where(solvable, np.maximum(sse, 0) / np.maximum(n - 3, 1), np.inf)
        far_z = 1.0 / np.maximum(ms - 2 * np.sqrt(np.maximum(css, 0)), ms / 10)
        return Windows(coef, residual, n, far_z)


class NoiseFloor:
    """The frame's noise variance in inverse depth as a function of depth: the median residual
    of the 5 x 5 windows in each depth bin (ratio DEPTH_BIN), interpolated between bins, at least
    the quantisation's."""

    def __init__(self, spread2: np.ndarray, z: np.ndarray, quantum: float):
        bins = np.floor(np.log(z) / np.log(DEPTH_BIN)).astype(np.int64)
        found = np.unique(bins)
        self.log_z = (found + 0.5) * np.log(DEPTH_BIN)
        self.values = np.array([np.median(spread2[bins == b]) for b in found])
        self.quantum = quantum

    def __call__(self, depth: np.ndarray) -> np.ndarray:
        depth = np.maximum(depth, 1e-6)
        value = np.interp(np.log(depth), self.log_z, self.values)
        return np.maximum(value, self.quantum**2 / 12 / depth**4)  # a depth step q: q / z^2 in s


def _noise_radius(floor: np.ndarray, z: np.ndarray, focal: float) -> np.ndarray:
    """The window radius, pixels, whose fit brings inverse-depth noise of variance `floor` at
    depth `z` down to TARGET_DEG: the slope of N = (2r + 1)^2 points over (2r + 1) / focal of the
    image plane has a standard error of sqrt(12 floor / N) / span, times z (the plane's
    distance, at most z) for the normal."""
    span_needed = np.sqrt(12 * floor) * z * focal / np.radians(TARGET_DEG)
    return 0.5 * (np.sqrt(span_needed) - 1)


def _fit(fits: _Fits, floor: NoiseFloor, largest: np.ndarray) -> np.ndarray:
    """(K, 3) the fit (a, b, c) each pixel takes: of its largest window size (at most
    `largest`) whose window (centred, else at a corner) leaves a residual of at most
    NOISE_FACTOR times the noise floor at the window's far depth (a window across a slanted
    surface reaches noisier depths); the smallest size's best where none does."""
    k = len(largest)
    chosen = np.zeros((k, 3))
    todo = np.arange(k)
    for r in sorted(SCALES, reverse=True):
        last = r == min(SCALES)
        idx = todo if last else todo[largest[todo] >= r]
        if len(idx) == 0:
            continue
        enough = max(6, (2 * r + 1) ** 2 // 3)  # points for a plane, not a few stray pixels
        centred = fits.at(r, 0, 0, idx)
        best_coef = centred.coef
        best = np.where(centred.points >= enough, centred.residual, np.inf)
        ok = best <= NOISE_FACTOR * floor(centred.far_z)
        off = ~ok  # a centred window that fits is kept: curved surfaces need it, a corner's
        for dy, dx in corners(r):  # is biased
            shifted = fits.at(r, dy, dx, idx[off])
            spread = np.where(shifted.points >= enough, shifted.residual, np.inf)
            good = (spread <= NOISE_FACTOR * floor(shifted.far_z)) & (spread < best[off])
            take = np.flatnonzero(off)[good]
            best[take], best_coef[take], ok[take] = spread[good], shifted.coef[good], True
        if last:
            ok = np.isfinite(best)
        chosen[idx[ok]] = best_coef[ok]
        todo = np.setdiff1d(todo, idx[ok], assume_unique=True)
    return chosen


def corners(r: int) -> tuple[tuple[int, int], ...]:
    """The shifts that put a pixel at each corner of its radius-r window."""
    return ((-r, -r), (-r, r), (r, -r), (r, r))


def bilateral(n: np.ndarray, z: np.ndarray, focal: float, radius_m: float, edge: float):
    """(H, W, 3) normals `n` averaged over `radius_m` metres (at most SMOOTH_MAX_PX pixels)
    among neighbours whose normal is within LIKE_NORMAL and whose depth differs by less than
    `edge` of the pixel's; `z` (H, W) depth, 0 where invalid."""
    h, w = z.shape
    valid = (z > 0) & (np.abs(n).sum(-1) > 0)
    radius = np.clip(np.round(radius_m * focal / np.where(z > 0, z, np.inf)), 0, SMOOTH_MAX_PX)
    reach = int(radius[valid].max()) if valid.any() else 0
    total = np.zeros_like(n)
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            src = (slice(max(0, dy), h + min(0, dy)), slice(max(0, dx), w + min(0, dx)))
            dst = (slice(max(0, -dy), h + min(0, -dy)), slice(max(0, -dx), w + min(0, -dx)))
            near, centre = n[src], n[dst]
            use = (
                valid[src]
                & valid[dst]
                & (max(abs(dy), abs(dx)) <= radius[dst])
                & (np.sum(near * centre, -1) > LIKE_NORMAL)
                & (np.abs(z[src] - z[dst]) < edge * z[dst])
            )
            total[dst] += near * use[..., None]
    length = np.linalg.norm(total, axis=-1, keepdims=True)
    return np.where(valid[..., None] & (length > 0), total / np.maximum(length, 1e-300), n)
