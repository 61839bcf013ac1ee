"""Every Mitsuba plugin dsgen registers, for use in any Mitsuba scene: import this module after
`mi.set_variant(...)`. Integrators: dsgen_gbuffer (the deferred-shading buffers), dsgen_ao,
dsgen_direct (L; with a `thinlens` sensor, the dof reference), dsgen_gi, dsgen_do, dsgen_ibl;
BSDF: dsgen_phong (dsgen's materials).

`mi.render` runs integrators inside a Dr.Jit custom operation, which wraps any error they raise
in a RuntimeError ("error while performing a custom differentiable operation") and keeps the
message in `__cause__`; `render` here checks the scene first, so that a dsgen plugin's refusal
is its own ValueError, message first."""

import mitsuba as mi

from dsgen.render import bsdf  # noqa: F401
from dsgen.render.integrators import ao, direct, do, gbuffer, gi, ibl  # noqa: F401


def render(scene, **kwargs):
    """mi.render(scene, **kwargs) (its keyword arguments); a scene a dsgen plugin cannot read is
    refused before rendering with the plugin's own ValueError, not wrapped in Dr.Jit's
    RuntimeError."""
    integrator = kwargs.get("integrator") or scene.integrator()
    check = getattr(integrator, "check", None)
    if check is not None:
        check(scene, kwargs.get("sensor", 0))
    return mi.render(scene, **kwargs)
