"""AO and depth of field at once, the classic way: shade the pinhole image with GTAO ambient
occlusion, L + ambient * Rdiff * AO, then blur it with the gather depth of field, as the multi
reference puts the same shading through the thin lens."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dsgen.assess.baselines import dof, gtao
from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.effects.multi import MultiParams


@dataclass(frozen=True)
class MultiDoFAOParams:
    taps: int = dof.GatherDoFParams.taps
    """Depth of field: spiral samples per field (far and near)."""
    slices: int = gtao.GTAOParams.slices
    """AO: GTAO slice directions per pixel."""
    steps: int = gtao.GTAOParams.steps
    """AO: depth-buffer samples per side of each slice."""
    ao_blur: int = 1
    """AO: radius in pixels of GTAO's depth-aware denoise (0: the raw estimate); narrower than
    GTAO's own default, as the lens blur hides most of the noise (data/bl/multi, 128 px: equal
    SSIM for 0, 1 and 2) and a wider one spreads occlusion past the effect radius."""
    max_radius: float = dof.GatherDoFParams.max_radius
    """Depth of field: largest CoC radius in pixels; larger ones are clamped to it."""
    depth_tolerance: float = dof.GatherDoFParams.depth_tolerance
    """Depth of field: relative depth difference within which a tap is the pixel's surface."""

    def __post_init__(self):
        self.lens(), self.ao()  # their checks

    def lens(self) -> dof.GatherDoFParams:
        return dof.GatherDoFParams(
            taps=self.taps, max_radius=self.max_radius, depth_tolerance=self.depth_tolerance
        )

    def ao(self) -> gtao.GTAOParams:
        return gtao.GTAOParams(slices=self.slices, steps=self.steps, blur=self.ao_blur)


def ambient(frame: Frame) -> torch.Tensor:
    """(B, 1, 1, 1) ambient radiance of each view: what the view drew, else the data set's
    setting (a fixed range's value), else the effect's default."""
    default = frame.effect_params.get("ambient", MultiParams().ambient.to_json())
    if isinstance(default, list | tuple):
        default = 0.5 * (float(default[0]) + float(default[1]))
    b = frame.shape[0]
    views = frame.views if len(frame.views) == b else [{}] * b
    values = [float(v.get("ambient", default)) for v in views]
    return torch.tensor(values, dtype=torch.float32, device=frame.device).view(b, 1, 1, 1)


def shade(frame: Frame, p: MultiDoFAOParams) -> torch.Tensor:
    ao = gtao.SPEC.shade(frame, p.ao())  # (B, 1, H, W), 1 on background
    pinhole = frame["L"][:, :3] + ambient(frame) * frame["Rdiff"][:, :3] * ao
    pinhole = torch.where(frame.mask, pinhole, torch.zeros_like(pinhole))
    return dof.blur(frame, pinhole, p.lens())


SPEC = BaselineSpec(
    name="multi-dof-ao",
    effect="multi",
    citation="Jimenez et al. 2016 (GTAO) + Jimenez 2014 (gather depth of field)",
    description="L + ambient * Rdiff * GTAO, then the gather-dof lens blur",
    params=MultiDoFAOParams,
    shade=shade,
    reads=("Ns", "Ps", "DfocalB", "Ds", "L", "Rdiff", "mask"),
    presets={"high": {"taps": 64, "slices": 8, "steps": 16}},
    ladder=(
        {"taps": 4, "slices": 1, "steps": 2},
        {"taps": 8, "slices": 1, "steps": 4},
        {"taps": 12, "slices": 2, "steps": 4},
        {"taps": 16, "slices": 2, "steps": 8},
        {"taps": 24, "slices": 4, "steps": 8},
        {"taps": 32, "slices": 4, "steps": 8},
        {"taps": 48, "slices": 4, "steps": 16},
        {"taps": 64, "slices": 8, "steps": 16},
        {"taps": 128, "slices": 8, "steps": 32},
    ),
)
