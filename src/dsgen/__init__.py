"""dsgen: data sets and Deep Shaders for screen-space shading (Nalbach et al., Deep Shading)."""

from importlib.metadata import version

__version__ = version("dsgen")
"""The one version string: the installed package's metadata (pyproject.toml)."""
