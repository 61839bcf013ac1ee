"""An environment map on the device: bilinear lookup by direction and importance sampling.

Lat-long convention of `dsgen.scene.envmaps` (Mitsuba's): u = atan2(d.x, -d.z) / 2 pi,
v = acos(d.y) / pi. Sampling picks a pixel with probability proportional to the largest
luminance of its footprint times sin(theta) (plus a small floor, so that every direction the
bilinear lookup can light has a density), then a uniform point in it; the density per solid
angle is p_pixel * W * H / (2 pi^2 sin(theta)).

The footprint is the 3 x 3 texels that a bilinear lookup inside the pixel reads. Weights from
the pixel's own texel alone let a sun's bilinear fringe fall into pixels drawn at the floor's
rate: those fireflies carried 74 % of do's squared error (courtyard, 64 spp). The pixel is
found by inverting the marginal distribution of rows, then the row's conditional one (binary
searches): monotone in both coordinates, so a stratified 2D point stays stratified over the
map. An alias table (one load a draw) scattered the points: ibl on room and do on courtyard
reached 1.3x and 1.8x white noise's equal-error factor at 64 spp, against 5.3x and 15.3x by
inversion, which costs 1.4x to 1.6x their time per sample.
"""

from __future__ import annotations

import sys
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.render import jit

FLOOR = 1e-3
"""Share of the mean luminance added to every pixel's sampling weight."""


def load(path: Path) -> np.ndarray:
    """(H, W, 3) float32 linear RGB from an .exr or .hdr file (Mitsuba's reader)."""
    try:
        image = np.array(
            mi.Bitmap(str(path)).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, False)
        )
    except RuntimeError as e:
        raise ValueError(
            f"cannot read environment map '{path}': {str(e).splitlines()[0]}"
        ) from None
    if image.ndim != 3 or image.shape[1] < 2 or not np.all(np.isfinite(image)):
        raise ValueError(f"environment map '{path}' must be a finite RGB lat-long image")
    if (image < 0).any():
        raise ValueError(
            f"environment map '{path}' has {int((image < 0).sum())} negative values; "
            "expected radiance >= 0"
        )
    h, w = image.shape[:2]
    if w != 2 * h:
        print(
            f"warning: environment map '{path}' is {w} x {h}, not 2:1; read as lat-long anyway",
            file=sys.stderr,
        )
    return image.astype(np.float32)


class Environment:
    """Radiance arriving from infinitely far away, by world direction."""

    @staticmethod
    def from_name(name: str) -> Environment:
        """A built-in map (`sky`, `studio`) or an .exr / .hdr path, read and checked."""
        from dsgen.scene import envmaps

        return Environment(load(envmaps.resolve(name)))

    def __init__(self, image: np.ndarray):
        self.height, self.width = image.shape[:2]
        lum = image @ np.array([0.2126, 0.7152, 0.0722], np.float32)
        sin_theta = np.sin((np.arange(self.height) + 0.5) / self.height * np.pi)[:, None]
        reach = footprint_max(np.maximum(lum, 0))
        weight = (reach + FLOOR * max(lum.mean(), 1e-6)) * sin_theta
        self.pmf = weight.ravel().astype(np.float64) / weight.sum()
        pmf32 = self.pmf.astype(np.float32)
        # Each texel carries its pixel's pmf as alpha, so a direction's radiance and density
        # come from the same four loads.
        rgba = np.concatenate([image, pmf32.reshape(self.height, self.width, 1)], axis=-1)
        self.data = jit.floats(rgba)
        # Inverse-CDF tables in float32: the marginal over rows, and per row the conditional one.
        grid = self.pmf.reshape(self.height, self.width)
        rows = grid.sum(1)
        self.marginal = jit.floats(np.minimum(np.cumsum(rows) / rows.sum(), 1.0))
        conditional = np.cumsum(grid, 1) / rows[:, None]
        conditional[:, -1] = 1.0
        self.conditional = jit.floats(conditional)

    def _invert(self, u: mi.Point2f, active: mi.Bool) -> tuple[mi.UInt32, mi.UInt32, mi.Point2f]:
        """(row, column, position inside the pixel) that inverting the marginal distribution at
        u.x, then the row's conditional one at u.y, gives (binary searches of inclusive CDFs)."""

        def invert(table: mi.Float, base: mi.UInt32 | int, size: int, x: mi.Float):
            k = dr.binary_search(0, size - 1, lambda k: self._at(table, base + k, active) < x)
            lo = dr.select(k > 0, self._at(table, base + dr.maximum(k, 1) - 1, active), 0.0)
            width = self._at(table, base + k, active) - lo
            return k, dr.clip((x - lo) / dr.maximum(width, 1e-30), 0.0, 0.99999994)

        i, fi = invert(self.marginal, 0, self.height, u.x)
        j, fj = invert(self.conditional, i * self.width, self.width, u.y)
        return i, j, mi.Point2f(fj, fi)

    @staticmethod
    def _at(table: mi.Float, k: mi.UInt32, active: mi.Bool) -> mi.Float:
        return dr.gather(mi.Float, table, k, active)

    def _texel(self, i: mi.UInt32, j: mi.UInt32, active: mi.Bool) -> tuple[mi.Color3f, mi.Float]:
        """(radiance, pmf) of pixel (i, j mod width): one packet load (ibl measured 8 % faster
        than three loads of R, G and B)."""
        index = i * self.width + j % self.width
        r, g, b, pmf = dr.gather(mi.ArrayXf, self.data, index, active, shape=(4, dr.width(index)))
        return mi.Color3f(r, g, b), pmf

    def eval(self, d: mi.Vector3f, active: mi.Bool = True) -> mi.Color3f:
        """Bilinear radiance from world direction d: wraps around in u, clamps at the poles
        (0 where not `active`, whose lanes read no memory)."""
        return self.lookup(self._uv(d), active)

    def eval_pdf(self, d: mi.Vector3f, active: mi.Bool) -> tuple[mi.Color3f, mi.Float]:
        """(radiance, `sample`'s solid-angle density) of world direction d: one lat-long
        mapping for both."""
        le, pmf = self._bilinear(self._uv(d), active)
        return le, self._density(pmf, polar_sine(d))

    def sample(
        self, u: mi.Point2f, active: mi.Bool
    ) -> tuple[mi.Vector3f, mi.Float, tuple[mi.Float, mi.Float]]:
        """(world direction, solid-angle density, lat-long point) of an importance-sampled
        direction; `lookup` of the point is its radiance, where it is needed."""
        i, j, inside = self._invert(u, active)
        pmf = self._texel(i, j, active)[1]  # the pmf `eval_pdf` reads: MIS weights sum to 1
        uu = (mi.Float(j) + inside.x) / self.width
        vv = (mi.Float(i) + inside.y) / self.height
        sin_t, cos_t = dr.sincos(vv * dr.pi)
        sin_p, cos_p = dr.sincos(uu * dr.two_pi)
        d = mi.Vector3f(sin_p * sin_t, cos_t, -cos_p * sin_t)
        return d, self._density(pmf, sin_t), (uu, vv)

    def _uv(self, d: mi.Vector3f) -> tuple[mi.Float, mi.Float]:
        """Lat-long coordinates in [0, 1)^2 of unit world direction d (theta by atan2 of its
        polar sine, which stays accurate at the poles where acos(d.y) does not)."""
        u = dr.atan2(d.x, -d.z) * dr.inv_two_pi
        return u - dr.floor(u), dr.atan2(polar_sine(d), d.y) * dr.inv_pi

    def lookup(self, uv: tuple[mi.Float, mi.Float], active: mi.Bool = True) -> mi.Color3f:
        """Bilinear radiance at lat-long point uv (0 where not `active`)."""
        return self._bilinear(uv, active)[0]

    def _bilinear(
        self, uv: tuple[mi.Float, mi.Float], active: mi.Bool
    ) -> tuple[mi.Color3f, mi.Float]:
        """(bilinear radiance, pmf of the pixel holding uv) at lat-long point uv: that pixel is
        the one of the four read that is nearest, so the density needs no load of its own."""
        u, v = uv
        x = u * self.width - 0.5
        y = dr.clip(v * self.height - 0.5, 0.0, self.height - 1.0)
        x0, y0 = dr.floor(x), dr.floor(y)
        fx, fy = x - x0, y - y0
        j0 = mi.UInt32(mi.Int32(x0) + self.width)  # x0 >= -1: shift to stay non-negative
        i0 = mi.UInt32(y0)
        i1 = dr.minimum(i0 + 1, self.height - 1)
        (c00, p00), (c01, p01) = self._texel(i0, j0, active), self._texel(i0, j0 + 1, active)
        (c10, p10), (c11, p11) = self._texel(i1, j0, active), self._texel(i1, j0 + 1, active)
        right, low = fx >= 0.5, fy >= 0.5
        pmf = dr.select(low, dr.select(right, p11, p10), dr.select(right, p01, p00))
        top, bottom = c00 * (1 - fx) + c01 * fx, c10 * (1 - fx) + c11 * fx
        return top * (1 - fy) + bottom * fy, pmf

    def _density(self, pmf: mi.Float, sin_theta: mi.Float) -> mi.Float:
        """Solid-angle density of a pixel drawn with `pmf`, at polar sine `sin_theta`."""
        return pmf * (self.width * self.height) / (2 * dr.pi * dr.pi * dr.maximum(sin_theta, 1e-6))


def footprint_max(lum: np.ndarray) -> np.ndarray:
    """(H, W) the largest of the 3 x 3 texels around each pixel (wrapping in u, clamped at the
    poles): every texel a bilinear lookup inside the pixel can read."""
    rows = np.maximum(lum, np.maximum(np.roll(lum, 1, 1), np.roll(lum, -1, 1)))
    up = np.concatenate([rows[:1], rows[:-1]])
    down = np.concatenate([rows[1:], rows[-1:]])
    return np.maximum(rows, np.maximum(up, down))


def polar_sine(d: mi.Vector3f) -> mi.Float:
    """sin(theta) of unit direction d, theta its angle to +y."""
    return dr.sqrt(dr.square(d.x) + dr.square(d.z))
