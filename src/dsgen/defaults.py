"""The defaults that several layers share, each defined once: the effects' parameters, the
Mitsuba plugins that render them, and the command line all read them from here."""

AO_RADIUS = 1.0
"""AO (and multi's, do's) occlusion radius, metres, world space."""
AO_WEIGHTING = "cosine"
"""AO weighting: cosine, or uniform (the paper's "percentage of directions")."""
GI_RADIUS = 2.0
"""GI's bounce radius, metres."""
DO_ENVMAP = "sky"
"""The environment map directional occlusion bakes."""
IBL_ENVMAP = "studio"
"""The environment map image-based lighting bakes."""
