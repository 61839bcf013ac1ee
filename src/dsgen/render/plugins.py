"""Every Mitsuba plugin dsgen registers, for use in any Mitsuba scene: import this module after
`mi.set_variant(...)`. Integrators: dsgen_gbuffer (the deferred-shading buffers), dsgen_ao,
dsgen_direct (L; with a `thinlens` sensor, the dof reference), dsgen_gi, dsgen_do, dsgen_ibl;
BSDF: dsgen_phong (dsgen's materials).

`mi.render` runs integrators inside a Dr.Jit custom operation, which wraps any error they raise
in a RuntimeError ("error while performing a custom differentiable operation") and keeps the
message in `__cause__`; `render` here is mi.render with that message at the top."""

import mitsuba as mi

from dsgen.render import bsdf  # noqa: F401
from dsgen.render.integrators import ao, direct, do, gbuffer, gi, ibl  # noqa: F401


def render(scene, *args, **kwargs):
    """mi.render(scene, ...); a dsgen plugin's refusal (a scene it cannot read) is raised as
    the plugin's own ValueError, its message first, not wrapped in Dr.Jit's RuntimeError."""
    try:
        return mi.render(scene, *args, **kwargs)
    except RuntimeError as e:
        if isinstance(e.__cause__, ValueError):
            raise e.__cause__ from None
        raise
