"""Per-view values as opaque kernel inputs: a new view then reuses the compiled kernels.

A Python float or tuple used in a Dr.Jit expression becomes a literal in the kernel; a different
value per view would compile a new kernel for every view (about 0.1 s each).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np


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
