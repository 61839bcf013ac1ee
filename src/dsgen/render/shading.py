"""The one shading model: normalised modified Phong lit by a point light with hard shadows.

f(wi, wo) = Rdiff / pi + Rspec (n + 2) / (2 pi) max(0, r . wo)^n, r the mirror of wi about N;
L = f I max(0, N . wi) / d^2 V. Ldiff keeps the diffuse term only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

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


@dataclass(frozen=True)
class Radiance:
    """A reference's radiance kernel in two stages: `at_hit` turns camera rays and their first
    hits into what a sample needs there (a tuple or dataclass of drjit arrays), `sample` turns
    that and the sampler into one sample's radiance. Where all samples of a pixel share its
    camera ray, `estimate` runs `at_hit` once per pixel and gathers its result for each sample.
    `miss`, where known, is every sample's radiance where the camera ray hits nothing, so that
    such pixels are not sampled at all."""

    at_hit: Callable[[mi.Ray3f, PrimaryHit], Any]
    sample: Callable[[Any, mi.Sampler], mi.Color3f]
    miss: float | None = None

    def __call__(self, ray: mi.Ray3f, first: PrimaryHit, sampler: mi.Sampler) -> mi.Color3f:
        """Both stages on the same lanes: samples with camera rays of their own."""
        return self.sample(self.at_hit(ray, first), sampler)


@dataclass
class Departure:
    """Where sample rays leave a first hit: its position and geometric normal, all that
    `spawn_ray` reads. A pixel holds these 6 floats where a SurfaceInteraction3f holds ~40."""

    p: mi.Point3f
    n: mi.Normal3f

    def spawn_ray(self, d: mi.Vector3f) -> mi.Ray3f:
        """The ray leaving along d, offset along the geometric normal as Mitsuba offsets it."""
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.p, si.n = self.p, self.n
        return si.spawn_ray(d)


def first_hit(ray: mi.Ray3f, first: PrimaryHit) -> tuple[Departure, mi.Bool, mi.Vector3f]:
    """The `at_hit` of kernels whose samples only leave the first hit: (where rays leave it,
    whether there is one, its camera-facing shading normal)."""
    si, hit, n = first
    return Departure(si.p, si.n), hit, n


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


def incident_light(
    scene: mi.Scene,
    si: mi.SurfaceInteraction3f,
    n: mi.Vector3f,
    light_pos: mi.Point3f,
    intensity: mi.Color3f,
    active: mi.Bool,
    coherent: bool = True,
) -> tuple[mi.Vector3f, mi.Color3f, mi.Bool]:
    """(unit direction to the point light, I cos / d^2, lit) at hits `si` with normal n: lit
    where the light is above the surface and its shadow ray is unblocked."""
    to_light = light_pos - si.p
    dist2 = dr.squared_norm(to_light)
    wi = to_light * dr.rsqrt(dist2)
    cos = dr.dot(n, wi)
    lit = active & (cos > 0)
    # Shadow rays from camera hits towards one point are coherent; Embree's coherent mode is
    # ~5x faster on them (not on rays from scattered bounce points).
    lit &= ~scene.ray_test(si.spawn_ray_to(light_pos), coherent, lit)
    return wi, cos / dist2 * intensity, lit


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
    wi, scale, lit = incident_light(scene, si, n, light_pos, intensity, active)
    f, fd = phong(mat, n, wi, wo)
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
) -> Radiance:
    """Radiance kernel for `estimate`: direct light L at the first hit, plus what `extra` adds
    there (an effect's own term); 0 where rays miss. L needs no sample, so shared hits compute
    it once per pixel. `dsgen_direct` runs it on any Mitsuba scene."""

    def at_hit(ray: mi.Ray3f, first: PrimaryHit):
        si, hit, n = first
        mat = material_at(si, hit)
        L, _ = direct_light(scene, si, n, -ray.d, mat, position, intensity, hit)
        return si, hit, n, mat, dr.select(hit, L, 0.0)

    def sample(state, sampler: mi.Sampler) -> mi.Color3f:
        si, hit, n, mat, L = state
        if extra is None:
            return L
        return L + dr.select(hit, extra(si, n, mat, sampler, hit), 0.0)

    return Radiance(at_hit, sample, miss=0.0)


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


def phong_sample(mat: SurfaceMaterial, n: mi.Vector3f, wo: mi.Vector3f, u2: mi.Point2f):
    """A direction wi from the lobe mixture: u2.x below the diffuse share picks the diffuse
    lobe, and is then stretched back to [0, 1) as x, so that each lobe keeps the stratification
    of u2 (a separate lobe draw left each lobe a random subset of a pixel's points: ibl
    converged slower). Cosine around n (cos a = sqrt(1 - x)), or cos^n around the mirror of wo
    (cos a = x^(1 / (n + 1))); one frame and one sincos for whichever lobe is picked."""
    pd = diffuse_share(mat)
    diffuse = u2.x < pd
    x = dr.select(diffuse, u2.x / pd, (u2.x - pd) / (1 - pd))
    x = dr.clip(x, 0.0, 0.99999994)
    cos_a = dr.select(diffuse, dr.safe_sqrt(1 - x), dr.power(x, 1.0 / (mat.rgloss + 1)))
    sin_a = dr.safe_sqrt(1 - cos_a * cos_a)
    s, c = dr.sincos(dr.two_pi * u2.y)
    axis = mi.Frame3f(dr.select(diffuse, n, reflect(wo, n)))
    return axis.to_world(mi.Vector3f(sin_a * c, sin_a * s, cos_a))


def phong_eval_pdf(
    mat: SurfaceMaterial, n: mi.Vector3f, wo: mi.Vector3f, wi: mi.Vector3f
) -> tuple[mi.Color3f, mi.Float]:
    """(full BRDF value, `phong_sample`'s density) of light direction wi, sharing the lobe's one
    power (r . wo with r the mirror of wi equals wi . the mirror of wo)."""
    lobe = dr.power(dr.maximum(dr.dot(reflect(wo, n), wi), 0.0), mat.rgloss) * (0.5 * dr.inv_pi)
    cos = dr.dot(n, wi)
    pd = diffuse_share(mat)
    f = mat.rdiff * dr.inv_pi + mat.rspec * (mat.rgloss + 2) * lobe
    pdf = dr.select(cos > 0, pd * cos * dr.inv_pi + (1 - pd) * (mat.rgloss + 1) * lobe, 0.0)
    return f, pdf


def phong_pdf(mat: SurfaceMaterial, n: mi.Vector3f, wo: mi.Vector3f, wi: mi.Vector3f) -> mi.Float:
    """Solid-angle density of `phong_sample` giving wi; 0 below the surface (the BRDF value
    `phong_eval_pdf` computes beside it is never evaluated: Dr.Jit traces only what is used)."""
    return phong_eval_pdf(mat, n, wo, wi)[1]
