"""The one shading model: normalised modified Phong lit by a point light with hard shadows.

f(wi, wo) = Rdiff / pi + Rspec (n + 2) / (2 pi) max(0, r . wo)^n, r the mirror of wi about N;
L = f I max(0, N . wi) / d^2 V. Ldiff keeps the diffuse term only.
"""

from __future__ import annotations

from collections.abc import Callable

import drjit as dr
import mitsuba as mi

from dsgen.render import jit
from dsgen.render.geometry import RenderScene
from dsgen.render.materials import MaterialAt, MaterialTable, SurfaceMaterial, view_materials
from dsgen.scene.model import PointLight

Extra = Callable[
    [mi.SurfaceInteraction3f, mi.Vector3f, SurfaceMaterial, mi.Sampler, mi.Bool], mi.Color3f
]
"""A term an effect adds to the direct light at the first hit: (si, n, material, sampler, hit)."""


def facing(n: mi.Vector3f, wo: mi.Vector3f) -> mi.Vector3f:
    """`n` flipped where needed so that it faces direction `wo`."""
    return dr.select(dr.dot(n, wo) < 0, -n, n)


HORIZON = 1e-3
"""How far above the horizon (cosine to the viewer) a bent shading normal ends."""


def shading_normal(si: mi.SurfaceInteraction3f, wo: mi.Vector3f) -> mi.Vector3f:
    """The unit shading normal seen from direction `wo`: the interpolated normal (the geometric
    one on flat meshes) on the side of the surface that faces `wo`; where an interpolated normal
    still faces away (a smooth mesh at its silhouette, which a rasterizer would show facing
    away), it is bent towards `wo` to just above the horizon. So N . wo > 0, and Ns . Ps < 0,
    at every visible point, by this rule."""
    ng = facing(si.n, wo)
    ns = si.sh_frame.n
    ns = dr.select(dr.dot(ns, ng) < 0, -ns, ns)
    d = dr.dot(ns, wo)
    return dr.select(d <= 0, dr.normalize(ns + (HORIZON - d) * wo), ns)


PrimaryHit = tuple[mi.SurfaceInteraction3f, mi.Bool, mi.Vector3f]
"""(si, hit, n) of camera rays: their first intersection, whether there is one, and its shading
normal facing the camera."""


def primary_hit(scene: mi.Scene, ray: mi.Ray3f) -> PrimaryHit:
    """(si, hit, n) of camera rays: the coherent first intersection, whether there is one, and
    its shading normal facing the camera (`shading_normal`)."""
    si = scene.ray_intersect(ray, mi.RayFlags.All, True)  # coherent: ~5x faster here
    return si, si.is_valid(), shading_normal(si, -ray.d)


def mis_weight(pdf_own: mi.Float, pdf_other: mi.Float) -> mi.Float:
    """The power heuristic (beta 2) of a sample drawn with density `pdf_own` against a second
    strategy of density `pdf_other`."""
    return dr.square(pdf_own) / (dr.square(pdf_own) + dr.square(pdf_other))


def phong(
    mat: SurfaceMaterial, n: mi.Vector3f, wi: mi.Vector3f, wo: mi.Vector3f
) -> tuple[mi.Color3f, mi.Color3f]:
    """(full, diffuse-only) BRDF values for unit normal n, unit light dir wi, unit view dir wo."""
    r = reflect(wi, n)
    lobe = dr.power(dr.maximum(dr.dot(r, wo), 0.0), mat.rgloss)
    diffuse = mat.rdiff * dr.inv_pi
    return diffuse + mat.rspec * (mat.rgloss + 2) * (0.5 * dr.inv_pi) * lobe, diffuse


def direct_light(
    scene: mi.Scene,
    si: mi.SurfaceInteraction3f,
    n: mi.Vector3f,
    wo: mi.Vector3f,
    mat: SurfaceMaterial,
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
    # Shadow rays towards one point are coherent too; Embree's coherent mode is ~5x faster.
    lit &= ~scene.ray_test(si.spawn_ray_to(light_pos), True, lit)
    f, fd = phong(mat, n, wi, wo)
    scale = cos / dist2 * intensity
    return dr.select(lit, f * scale, 0.0), dr.select(lit, fd * scale, 0.0)


def point_light(light: PointLight) -> tuple[mi.Point3f, mi.Color3f]:
    """A view's point light as device arrays (position, intensity)."""
    return jit.point(light.position), jit.color(light.intensity)


def direct_radiance(
    scene: mi.Scene,
    material_at: MaterialAt,
    position: mi.Point3f,
    intensity: mi.Color3f,
    extra: Extra | None = None,
):
    """Radiance kernel for `estimate`: direct light L at the first hit, plus what `extra` adds
    there (an effect's own term); 0 where rays miss. `dsgen_direct` runs it on any Mitsuba
    scene."""

    def radiance(ray: mi.Ray3f, first: PrimaryHit, sampler: mi.Sampler) -> mi.Color3f:
        si, hit, n = first
        wo = -ray.d
        mat = material_at(si, hit)
        L, _ = direct_light(scene, si, n, wo, mat, position, intensity, hit)
        if extra is not None:
            L += extra(si, n, mat, sampler, hit)
        return dr.select(hit, L, 0.0)

    return radiance


def shade(rs: RenderScene, table: MaterialTable, light: PointLight, extra: Extra | None = None):
    """`direct_radiance` of a dsgen view: its scene, material table and light."""
    return direct_radiance(rs.mi_scene, view_materials(rs, table), *point_light(light), extra)


def reflect(w: mi.Vector3f, n: mi.Vector3f) -> mi.Vector3f:
    """Mirror of direction w about the unit normal n."""
    return 2 * dr.dot(n, w) * n - w


def diffuse_share(mat: SurfaceMaterial) -> mi.Float:
    """Chance of sampling the diffuse lobe: its share of the mean albedo (1 without specular)."""
    d, s = dr.mean(mat.rdiff), dr.mean(mat.rspec)
    return dr.select(d + s > 0, d / (d + s), 1.0)


def phong_sample(
    mat: SurfaceMaterial, n: mi.Vector3f, wo: mi.Vector3f, u: mi.Float, u2: mi.Point2f
):
    """A direction wi from the lobe mixture: cosine around n, or cos^n around the mirror of wo."""
    lobe = mi.Frame3f(reflect(wo, n))
    cos_a = dr.power(u2.x, 1.0 / (mat.rgloss + 1))
    sin_a = dr.safe_sqrt(1 - cos_a * cos_a)
    s, c = dr.sincos(dr.two_pi * u2.y)
    specular = lobe.to_world(mi.Vector3f(sin_a * c, sin_a * s, cos_a))
    diffuse = mi.Frame3f(n).to_world(mi.warp.square_to_cosine_hemisphere(u2))
    return dr.select(u < diffuse_share(mat), diffuse, specular)


def phong_pdf(mat: SurfaceMaterial, n: mi.Vector3f, wo: mi.Vector3f, wi: mi.Vector3f) -> mi.Float:
    """Solid-angle density of `phong_sample` giving wi; 0 below the surface."""
    pd = diffuse_share(mat)
    cos = dr.dot(n, wi)
    spec = (
        (mat.rgloss + 1)
        * (0.5 * dr.inv_pi)
        * dr.power(dr.maximum(dr.dot(reflect(wo, n), wi), 0.0), mat.rgloss)
    )
    return dr.select(cos > 0, pd * cos * dr.inv_pi + (1 - pd) * spec, 0.0)
