"""The one shading model: normalised modified Phong lit by a point light with hard shadows.

f(wi, wo) = Rdiff / pi + Rspec (n + 2) / (2 pi) max(0, r . wo)^n, r the mirror of wi about N;
L = f I max(0, N . wi) / d^2 V. Ldiff keeps the diffuse term only.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from dsgen.render.materials import Hit


def phong(
    hit: Hit, n: mi.Vector3f, wi: mi.Vector3f, wo: mi.Vector3f
) -> tuple[mi.Color3f, mi.Color3f]:
    """(full, diffuse-only) BRDF values for unit normal n, unit light dir wi, unit view dir wo."""
    r = 2 * dr.dot(n, wi) * n - wi
    lobe = dr.power(dr.maximum(dr.dot(r, wo), 0.0), hit.rgloss)
    diffuse = hit.rdiff * dr.inv_pi
    return diffuse + hit.rspec * (hit.rgloss + 2) * (0.5 * dr.inv_pi) * lobe, diffuse


def direct_light(
    scene: mi.Scene,
    si: mi.SurfaceInteraction3f,
    n: mi.Vector3f,
    wo: mi.Vector3f,
    hit: Hit,
    light_pos: mi.Point3f,
    intensity: mi.Color3f,
    active: mi.Bool,
) -> tuple[mi.Color3f, mi.Color3f]:
    """(L, Ldiff) at hits `si` with camera-facing normal n, seen from direction wo."""
    to_light = light_pos - si.p
    dist2 = dr.squared_norm(to_light)
    wi = to_light * dr.rsqrt(dist2)
    cos = dr.dot(n, wi)
    lit = active & (cos > 0)
    lit &= ~scene.ray_test(si.spawn_ray_to(light_pos), lit)
    f, fd = phong(hit, n, wi, wo)
    scale = cos / dist2 * intensity
    return dr.select(lit, f * scale, 0.0), dr.select(lit, fd * scale, 0.0)
