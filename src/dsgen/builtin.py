"""Where the built-in scenes and maps live: inside an installed wheel as the data packages
dsgen._scenes and dsgen._textures (found with importlib.resources); in a source checkout or an
editable install, the repository's scenes/ and textures/ that the wheel is built from."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[2]
"""The repository root, when dsgen runs from its source tree (src/dsgen)."""


def folder(name: str, source: str) -> Path:
    """The data folder `name` inside the installed package, else `source` of the checkout."""
    installed = Path(str(resources.files("dsgen"))) / name
    path = installed if installed.is_dir() else CHECKOUT / source
    if not path.is_dir():
        raise ValueError(
            f"dsgen's built-in {source}/ is missing (looked in '{installed}' and '{path}'); "
            "reinstall dsgen-deep-shading"
        )
    return path


def scenes() -> Path:
    return folder("_scenes", "scenes")


def envmaps() -> Path:
    return folder("_textures", "textures") / "env"
