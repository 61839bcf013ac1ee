"""Every Mitsuba plugin dsgen registers, for use in any Mitsuba scene: import this module after
`mi.set_variant(...)`. Integrators: dsgen_gbuffer (the deferred-shading buffers), dsgen_ao,
dsgen_direct (L; with a `thinlens` sensor, the dof reference), dsgen_gi, dsgen_do, dsgen_ibl;
BSDF: dsgen_phong (dsgen's materials)."""

from dsgen.render import bsdf  # noqa: F401
from dsgen.render.integrators import ao, direct, do, gbuffer, gi, ibl  # noqa: F401
