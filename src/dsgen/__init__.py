"""dsgen: data sets and Deep Shaders for screen-space shading (Nalbach et al., Deep Shading)."""

DISTRIBUTION = "dsgen-deep-shading"
"""The name on the package index (`dsgen` there is an unrelated project)."""


def __getattr__(name: str) -> str:
    """`__version__`, the one version string: the installed package's metadata
    (pyproject.toml), read on first use, so that `import dsgen` costs nothing before the
    command line's stop handlers are in place (`dsgen.entry`)."""
    if name != "__version__":
        raise AttributeError(f"module 'dsgen' has no attribute {name!r}")
    from importlib.metadata import version

    globals()["__version__"] = value = version(DISTRIBUTION)
    return value
