"""An environment map on the device: bilinear lookup by direction and importance sampling.

Lat-long convention of `dsgen.scene.envmaps` (Mitsuba's): u = atan2(d.x, -d.z) / 2 pi, v = acos(d.y)
/ pi. Sampling picks a pixel with probability proportional to luminance * sin(theta) (plus a small
floor, so that every direction the bilinear lookup can light has a density), then a uniform point
in it; the density per solid angle is p_pixel * W * H / (2 pi^2 sin(theta)). The pixel is drawn
from an alias table (Walker, Vose): one packet load per sample, where a search of the cumulative
distribution took about log2(W H) dependent ones.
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
        weight = (np.maximum(lum, 0) + FLOOR * max(lum.mean(), 1e-6)) * sin_theta
        self.pmf = weight.ravel().astype(np.float64) / weight.sum()
        pmf32 = self.pmf.astype(np.float32)
        # Each texel carries its pixel's pmf as alpha, so a direction's radiance and density
        # come from the same four loads.
        rgba = np.concatenate([image, pmf32.reshape(self.height, self.width, 1)], axis=-1)
        self.data = jit.floats(rgba)
        # Alias entries as packets (acceptance, alias index bits, its pmf, the alias's pmf):
        # one load per draw, where there were three (do 3 %, ibl 6 to 9 % faster with the
        # texels' pmf, side by side).
        prob, alias = alias_table(self.pmf)
        entries = np.stack(
            [prob.astype(np.float32), alias.view(np.float32), pmf32, pmf32[alias]], axis=-1
        )
        self.alias = jit.floats(entries)

    def _pick(self, u: mi.Float, active: mi.Bool) -> tuple[mi.UInt32, mi.Float, mi.Float]:
        """(pixel index drawn with the pmf, its pmf, u's remaining uniform fraction) by the
        alias table."""
        n = self.width * self.height
        x = u * n
        i = dr.minimum(mi.UInt32(x), n - 1)
        frac = x - mi.Float(i)
        prob, alias, pmf, pmf_alias = dr.gather(
            mi.ArrayXf, self.alias, i, active, shape=(4, dr.width(i))
        )
        keep = frac < prob
        index = dr.select(keep, i, dr.reinterpret_array(mi.UInt32, alias))
        rest = dr.select(
            keep, frac / dr.maximum(prob, 1e-30), (frac - prob) / dr.maximum(1 - prob, 1e-30)
        )
        return index, dr.select(keep, pmf, pmf_alias), dr.clip(rest, 0.0, 0.99999994)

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
        index, pmf, rest = self._pick(u.x, active)
        i, j = index // self.width, index % self.width
        uu = (mi.Float(j) + rest) / self.width
        vv = (mi.Float(i) + u.y) / self.height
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


def polar_sine(d: mi.Vector3f) -> mi.Float:
    """sin(theta) of unit direction d, theta its angle to +y."""
    return dr.sqrt(dr.square(d.x) + dr.square(d.z))


def alias_table(pmf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An alias table of a pmf: (acceptance probability, alias) per entry, so that entry i is
    drawn as i with chance prob[i] / n and as alias[i] with (1 - prob[i]) / n.

    Vose's pairing in vectorised rounds (a Python loop took 7.5 s for a 4K map): every light
    entry (n pmf < 1) takes its deficit from the heavy entry in whose share of the cumulative
    excess its cumulative deficit starts; heavies left below 1 are light in the next round.
    A heavy never gives more than it has beyond 1 plus one light's deficit, so no weight turns
    negative, and each round leaves at most the heavies open."""
    n = len(pmf)
    scaled = pmf * n
    prob, alias = np.ones(n), np.arange(n, dtype=np.uint32)
    open_ = np.arange(n)
    while True:
        light, heavy = open_[scaled[open_] < 1.0], open_[scaled[open_] >= 1.0]
        deficit = 1.0 - scaled[light]
        giver = np.searchsorted(
            np.cumsum(scaled[heavy] - 1.0), np.cumsum(deficit) - deficit, "right"
        )
        paired = giver < len(heavy)
        if not paired.any():  # done, or only rounding left: those entries keep prob 1
            return prob, alias
        taken = light[paired]
        prob[taken], alias[taken] = scaled[taken], heavy[giver[paired]]
        scaled[heavy] -= np.bincount(giver[paired], deficit[paired], minlength=len(heavy))
        open_ = np.concatenate([light[~paired], heavy])
