"""Host values as kernel inputs: per-view values as opaque inputs, so that a new view reuses the
compiled kernels, and tables as aligned device arrays.

A Python float or tuple used in a Dr.Jit expression becomes a literal in the kernel; a different
value per view would compile a new kernel for every view (about 0.1 s each).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np


def floats(a: np.ndarray) -> mi.Float:
    """a's values, flattened to float32, as a device array starting on a 64-byte boundary.
    Dr.Jit maps a numpy array's memory in place and numpy aligns only to 16 bytes: map texel
    packets at 16 mod 32 made ibl and do 1.5x slower than at 0 mod 32 (Zen 3, side by side)."""
    a = np.ascontiguousarray(a, np.float32).ravel()
    buffer = np.empty(a.size + 16, np.float32)
    start = -buffer.ctypes.data % 64 // 4
    aligned = buffer[start : start + a.size]
    aligned[:] = a
    return mi.Float(aligned)


def scalar(v: float) -> mi.Float:
    return dr.opaque(mi.Float, float(v))


def point(p) -> mi.Point3f:
    return dr.opaque(mi.Point3f, [float(x) for x in p])


def color(c) -> mi.Color3f:
    return dr.opaque(mi.Color3f, [float(x) for x in c])


def matrix3(m: np.ndarray) -> mi.Matrix3f:
    out = mi.Matrix3f(np.asarray(m, float).tolist())
    dr.make_opaque(out)
    return out
