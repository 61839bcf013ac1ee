"""Renderer primitives (geometry, materials, shading, film, attributes, environment maps,
integrators): they know no effect, and they are the only modules that import mitsuba and drjit
at module level."""
