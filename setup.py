"""The package list (the rest is pyproject.toml): dsgen's packages from src/, and the top-level
scenes/ and textures/ folders mapped into it as dsgen._scenes and dsgen._textures, so that a
wheel carries the built-in scenes and maps (found with importlib.resources)."""

from setuptools import find_packages, setup

ASSETS = {
    "dsgen._scenes": "scenes",
    "dsgen._scenes.examples": "scenes/examples",
    "dsgen._textures": "textures",
    "dsgen._textures.env": "textures/env",
}
"""Each asset folder as a package of its own: setuptools warns of a data folder that is not."""

setup(packages=[*find_packages("src"), *ASSETS], package_dir={"": "src", **ASSETS})
