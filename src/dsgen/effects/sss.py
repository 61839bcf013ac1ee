"""Sub-surface scattering (paper Sec. 5): the Christensen-Burley profile summed over the visible
surface of each object, in screen space (`burley.scatter`), from the attribute pass alone."""

from __future__ import annotations

from dataclasses import dataclass

from dsgen.effects import burley
from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext


@dataclass(frozen=True)
class SSSParams:
    max_radius: int = 16
    """Largest kernel radius, pixels: profile energy beyond it is dropped."""
    energy: float = 0.99
    """Share of the profile's energy the kernel should hold (sets its radius up to the cap)."""

    def __post_init__(self):
        if not 1 <= self.max_radius <= 64:
            raise ValueError(f"max_radius must be in [1, 64] pixels, got {self.max_radius}")
        if not 0 < self.energy < 1:
            raise ValueError(f"energy must be in (0, 1), got {self.energy}")


def make_renderer(params: SSSParams):
    """Deterministic given the G-buffer: no ray is traced, --spp is unused."""

    def render(ctx: ViewContext) -> EffectOutput:
        a = ctx.attributes
        image = burley.scatter(
            a["Ps"],
            a["Ns"],
            a["L"],
            a["Rdiff"],
            a["Rscatt"],
            a["object"],
            a["mask"][..., 0] > 0,
            float(ctx.view.camera.K[0, 0]),
            params.max_radius,
            params.energy,
        )
        return EffectOutput(image)

    return render


SPEC = EffectSpec(
    name="sss",
    description="sub-surface scattering: Christensen-Burley profile over each object's pixels",
    inputs=("Ps", "Rscatt", "L"),
    reference="RGB",
    mono=True,
    spp=1,
    test_spp=1,
    params=SSSParams,
    make_renderer=make_renderer,
    sampled=False,
    texture_prob=1.0,
)
