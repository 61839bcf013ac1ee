"""Image-based lighting (paper Sec. 5): one fixed environment map reflected through the Phong BRDF
of the visible point, unshadowed (incoming light is taken as unblocked, as in the paper).

Each sample draws one direction from the environment map and one from the Phong lobes and
combines them with the power heuristic (multiple importance sampling), so that both sharp
lights in the map and glossy lobes converge.

The estimator is the `dsgen_ibl` integrator's (`render/integrators/ibl.py`), which runs on any
Mitsuba scene too.
"""

from __future__ import annotations

from dataclasses import dataclass

from dsgen import defaults
from dsgen.effects.base import EffectOutput, EffectSpec, ViewContext
from dsgen.scene import envmaps


@dataclass(frozen=True)
class IBLParams:
    envmap: str = defaults.IBL_ENVMAP
    """Built-in map name (sky, studio) or a path to an equirectangular .exr / .hdr."""

    def __post_init__(self):
        envmaps.resolve(self.envmap)


def make_renderer(params: IBLParams):
    """ibl references with the `dsgen_ibl` kernel on the view's materials."""
    from dsgen.render.environment import Environment
    from dsgen.render.integrators.ibl import ibl_radiance
    from dsgen.render.materials import view_materials

    env = Environment.from_name(params.envmap)

    def render(ctx: ViewContext) -> EffectOutput:
        image, error = ctx.estimate(
            ibl_radiance(ctx.rs.mi_scene, view_materials(ctx.rs, ctx.table), env)
        )
        return EffectOutput(image, stderr=error)

    return render


SPEC = EffectSpec(
    name="ibl",
    description="image-based lighting: a fixed environment map through Phong, unshadowed",
    inputs=("Nw", "Cw", "Rdiff", "Rspec", "Rgloss"),
    reference="RGB",
    mono=False,
    u0=300,
    levels=1,
    kernel=1,
    params=IBLParams,
    make_renderer=make_renderer,
    bakes_environment=True,
)
