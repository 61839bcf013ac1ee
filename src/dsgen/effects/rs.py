"""Real Shading (paper Sec. 5, Table 1 row RS): photographs of real objects under fixed real
lighting, predicted from camera-space normals alone (RGB network, u0 16, 5 levels, kernel 5).

Captured, not rendered: `dsgen ingest rgbd` writes its data sets from RGB-D frames (Ns from the
depth, the photograph as the reference). The light is fixed in camera space, so a rotated or
flipped image would move it relative to the content: augmentation refuses both.
"""

from __future__ import annotations

from dataclasses import dataclass

from dsgen.effects.base import EffectSpec


@dataclass(frozen=True)
class RSParams:
    """Real Shading has no render parameters: its data is captured."""


def make_renderer(params: RSParams):
    raise ValueError(
        "effect 'rs' is captured, not rendered: write its data set from RGB-D frames with "
        "`dsgen ingest rgbd SRC --out DATA` (see the README's Real Shading section)"
    )


SPEC = EffectSpec(
    name="rs",
    description="real shading: captured RGB-D, the photograph predicted from camera-space Ns",
    inputs=("Ns",),
    reference="RGB",
    mono=False,
    u0=16,
    levels=5,
    kernel=5,
    params=RSParams,
    make_renderer=make_renderer,
    sampled=False,
    captured=True,
)
