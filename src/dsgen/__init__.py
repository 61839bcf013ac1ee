"""dsgen: data sets and Deep Shaders for screen-space shading (Nalbach et al., Deep Shading)."""

__version__ = "0.1.0"
