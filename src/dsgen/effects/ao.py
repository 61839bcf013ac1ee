"""Ambient occlusion (paper Sec. 5): ray traced, fixed world-space radius, cosine weighted."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsgen.effects.base import EffectSpec

MAX_SPP_PER_CALL = 256
WEIGHTINGS = ("cosine", "uniform")


@dataclass(frozen=True)
class AOParams:
    radius: float = 1.0
    """Occluders farther than this along a ray do not count, metres (world space)."""
    weighting: str = "cosine"
    """'cosine' (cosine-weighted AO) or 'uniform' (fraction of unblocked directions)."""

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"--ao-radius must be > 0, got {self.radius}")
        if self.weighting not in WEIGHTINGS:
            raise ValueError(
                f"unknown weighting {self.weighting!r}; known: {', '.join(WEIGHTINGS)}"
            )


def make_reference(params: AOParams):
    """A renderer of AO references with `dsgen_ao`, split into calls of at most 256 spp."""
    import mitsuba as mi

    from dsgen.render.integrators import ao  # noqa: F401  (registers dsgen_ao)
    from dsgen.render.sensor import sensor_for

    integrator = mi.load_dict(
        {"type": "dsgen_ao", "radius": params.radius, "weighting": params.weighting}
    )

    def render(rs, view, spp: int) -> np.ndarray:
        sensor = sensor_for(view.camera)
        total, done, call = None, 0, 0
        while done < spp:
            n = min(MAX_SPP_PER_CALL, spp - done)
            img = mi.render(
                rs.mc_scene, sensor=sensor, integrator=integrator, spp=n, seed=view.seed + call
            )
            part = np.array(img, dtype=np.float64)[..., :1] * n
            total = part if total is None else total + part
            done, call = done + n, call + 1
        return (total / spp).astype(np.float32)

    return render


SPEC = EffectSpec(
    name="ao",
    description="ambient occlusion, ray traced in world space with a fixed radius",
    inputs=("Ns", "Ps"),
    reference="AO",
    mono=True,
    u0=8,
    levels=6,
    kernel=3,
    resolution=512,
    spp=64,
    test_spp=1024,
    params=AOParams,
    make_reference=make_reference,
)
