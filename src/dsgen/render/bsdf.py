"""`dsgen_phong`: dsgen's shading model as a Mitsuba BSDF, so that a Mitsuba scene can carry dsgen
materials (for `dsgen_gbuffer` and the reference integrators) and Mitsuba's own integrators can
render them.

Parameters
----------
rdiff, rspec : rgb, default 0.5 and 0
    Phong diffuse and specular colours (Rdiff + Rspec <= 1 per channel conserves energy).
rgloss : float, default 1
    The Phong exponent n.
rscatt : rgb, default 0.01
    Mean free path per colour channel, metres (sss reads it; the BSDF itself does not).

Evaluation, sampling and density are `render.shading`'s `phong`, `phong_sample` and `phong_pdf`:
one implementation for dsgen's estimators and for Mitsuba's.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from dsgen.render.materials import SurfaceMaterial
from dsgen.render.shading import phong, phong_pdf, phong_sample


def _colour(props: mi.Properties, name: str, default: float) -> mi.ScalarColor3f:
    """An rgb property: a number, an <rgb> value (XML), or a constant rgb texture (dicts)."""
    value = props.get(name, default)
    if isinstance(value, int | float):
        return mi.ScalarColor3f(value)
    if isinstance(value, mi.Object):  # {"type": "rgb", ...} in a dict scene: a texture
        value = mi.traverse(value)["value"]
    return mi.ScalarColor3f(
        *(float(dr.slice(value[i]) if dr.is_jit_v(value) else value[i]) for i in range(3))
    )


class PhongBSDF(mi.BSDF):
    def __init__(self, props: mi.Properties):
        super().__init__(props)
        self.rdiff = _colour(props, "rdiff", 0.5)
        self.rspec = _colour(props, "rspec", 0.0)
        self.rscatt = _colour(props, "rscatt", 0.01)
        self.rgloss = float(props.get("rgloss", 1.0))
        if not self.rgloss >= 0:
            raise ValueError(f"dsgen_phong: rgloss must be >= 0, got {self.rgloss}")
        if any(self.rdiff[i] + self.rspec[i] > 1 + 1e-6 for i in range(3)):
            raise ValueError(
                f"dsgen_phong: rdiff + rspec must be <= 1 per channel, got {self.rdiff} + "
                f"{self.rspec}"
            )
        flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        if any(self.rspec[i] > 0 for i in range(3)):
            flags |= mi.BSDFFlags.GlossyReflection
        self.m_components = [flags]
        self.m_flags = flags

    def material(self) -> SurfaceMaterial:
        return SurfaceMaterial(
            mi.Color3f(self.rdiff),
            mi.Color3f(self.rspec),
            mi.Float(self.rgloss),
            mi.Color3f(self.rscatt),
        )

    def sample(self, ctx, si, sample1, sample2, active=True):
        n = mi.Vector3f(0, 0, 1)  # the local frame's normal
        mat = self.material()
        wo = phong_sample(mat, n, si.wi, sample2)
        bs = mi.BSDFSample3f()
        bs.wo = wo
        bs.pdf = phong_pdf(mat, n, si.wi, wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = mi.UInt32(0)
        value = self.eval(ctx, si, wo, active)
        ok = active & (bs.pdf > 0)
        return bs, dr.select(ok, value / dr.select(ok, bs.pdf, 1.0), 0.0)

    def eval(self, ctx, si, wo, active=True):
        cos_in, cos_out = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
        f, _ = phong(self.material(), mi.Vector3f(0, 0, 1), wo, si.wi)
        return dr.select(active & (cos_in > 0) & (cos_out > 0), f * cos_out, 0.0)

    def pdf(self, ctx, si, wo, active=True):
        pdf = phong_pdf(self.material(), mi.Vector3f(0, 0, 1), si.wi, wo)
        return dr.select(active & (mi.Frame3f.cos_theta(si.wi) > 0), pdf, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def eval_diffuse_reflectance(self, si, active=True):
        return mi.Color3f(self.rdiff)

    def to_string(self):
        return f"PhongBSDF[rdiff={self.rdiff}, rspec={self.rspec}, rgloss={self.rgloss}]"


mi.register_bsdf("dsgen_phong", lambda props: PhongBSDF(props))
