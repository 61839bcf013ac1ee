"""`dsgen_ao`: ray-traced ambient occlusion in world space with a fixed world-space radius.

Parameters
----------
radius : float, default 1.0
    Occluders farther than this (metres) along a ray do not count.
weighting : str, default "cosine"
    "cosine": cosine-weighted AO, (1/pi) integral of V cos over the hemisphere;
    "uniform": the fraction of unblocked hemisphere directions (the paper's wording).

Each sample traces one occlusion ray from its camera ray's first hit (under `dsgen render`, the
first hit is traced once per pixel: `render/estimate.py`); rays that miss the scene return 1
(nothing occludes the sky). The hemisphere is the camera-facing side of the shading normal.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from dsgen import defaults
from dsgen.render.integrators.base import ReferenceIntegrator
from dsgen.render.shading import Radiance, first_hit

WEIGHTINGS = ("cosine", "uniform")
"""The plugin's `weighting` values (validated here: the renderer knows no effect)."""


def occlusion(
    scene: mi.Scene,
    si: mi.SurfaceInteraction3f,
    n: mi.Vector3f,
    sampler: mi.Sampler,
    radius: float,
    cosine: bool,
    active: mi.Bool,
) -> mi.Float:
    """One-sample AO estimate at hits `si`: 1 if a ray in the hemisphere of the (camera-facing)
    normal n escapes `radius`, else 0; directions cosine-weighted or uniform."""
    u = sampler.next_2d(active)
    if cosine:
        local = mi.warp.square_to_cosine_hemisphere(u)
    else:
        local = mi.warp.square_to_uniform_hemisphere(u)
    ray = si.spawn_ray(mi.Frame3f(n).to_world(local))
    ray.maxt = dr.opaque(mi.Float, radius)
    return dr.select(scene.ray_test(ray, active), 0.0, 1.0)


def ao_radiance(scene: mi.Scene, radius: float, cosine: bool) -> Radiance:
    """Radiance kernel for `estimate`: per sample, 1 if one occlusion ray from the first hit
    escapes `radius` (1 where the camera ray misses), else 0."""

    def sample(first, sampler):
        si, hit, n = first
        visible = occlusion(scene, si, n, sampler, radius, cosine, hit)
        return mi.Color3f(dr.select(hit, visible, 1.0))

    return Radiance(first_hit, sample, miss=1.0)


class AOIntegrator(ReferenceIntegrator):
    def __init__(self, props: mi.Properties):
        super().__init__(props)
        self.radius = float(props.get("radius", defaults.AO_RADIUS))
        self.weighting = str(props.get("weighting", defaults.AO_WEIGHTING))
        if not self.radius > 0:
            raise ValueError(f"dsgen_ao: radius must be > 0, got {self.radius}")
        if self.weighting not in WEIGHTINGS:
            raise ValueError(
                f"dsgen_ao: unknown weighting {self.weighting!r}; known: {', '.join(WEIGHTINGS)}"
            )

    def kernel(self, scene):
        return ao_radiance(scene, self.radius, self.weighting == "cosine")

    def to_string(self):
        return f"AOIntegrator[radius={self.radius}, weighting={self.weighting}]"


mi.register_integrator("dsgen_ao", lambda props: AOIntegrator(props))
