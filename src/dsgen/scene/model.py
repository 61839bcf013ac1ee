"""The scene model every stage shares: objects as triangle meshes, optional fixed cameras, light."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np


class SceneError(ValueError):
    """A recipe or mesh that cannot become a scene; the message names the bad value."""


def triple(values: Iterable[float]) -> tuple[float, float, float]:
    """Three floats (a colour, a point) from three numbers: a sequence, an array, a generator."""
    x, y, z = values
    return float(x), float(y), float(z)


@dataclass(frozen=True)
class Material:
    """Per-object material: normalised modified Phong plus a mean free path for subsurface."""

    rdiff: tuple[float, float, float]
    """Diffuse colour; multiplied by the texture where one is assigned."""
    rspec: tuple[float, float, float]
    rgloss: float
    """Phong exponent n of the specular lobe."""
    rscatt: tuple[float, float, float] = (0.01, 0.01, 0.01)
    """Christensen-Burley mean free path per colour channel, metres."""
    texture: int = -1
    """Index into the texture pool, or -1 for none."""
    tile: float = 1.0
    """Box-mapped texture period, metres."""

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class AssetTexture:
    """An asset's base-colour image: (H, W, 3) float32 linear RGB (row 0 at the top), and the
    file it came from with its sha256 (a sample's json names them)."""

    image: np.ndarray
    path: str
    sha256: str


TEXTURE_MODES = ("random", "asset", "none")
"""Where an object's Rdiff texture comes from: the procedural pool, box-mapped with the view's
chance (the paper's protocol); the asset's own image through its UVs; or none."""


@dataclass(frozen=True)
class SceneObject:
    """One object (one material): float64 vertices (N, 3) in world space, int faces (M, 3), and
    what an asset brings: unit shading normals (N, 3) per vertex (None: flat shaded), texture
    coordinates (N, 2) (u right, v up, as OBJ and glTF after its flip) and a base-colour image."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    material: Material | None = None
    """A fixed material (the recipe's, or the asset's with material = "asset"); None means
    sampled per view."""
    normals: np.ndarray | None = None
    uv: np.ndarray | None = None
    texture: AssetTexture | None = None
    texture_mode: str = "random"
    """One of TEXTURE_MODES; "asset" needs `uv` and `texture`."""

    def asset_texture(self) -> AssetTexture:
        """The texture of an object with texture_mode "asset" (which needs one)."""
        if self.texture is None:
            raise SceneError(f'object {self.name!r} has texture = "asset" but no texture')
        return self.texture

    def moved(self, vertices: np.ndarray, normals: np.ndarray | None) -> SceneObject:
        """This object with new vertex positions and normals (an axis change)."""
        return dataclasses.replace(self, vertices=vertices, normals=normals)


@dataclass(frozen=True)
class CameraSpec:
    """A camera given by a recipe, already in world space (+Y up)."""

    origin: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov: float = 50.0


@dataclass(frozen=True)
class PointLight:
    """An isotropic point light: world position (metres) and RGB intensity (W/sr)."""

    position: tuple[float, float, float]
    intensity: tuple[float, float, float]

    def to_json(self) -> dict:
        return {"type": "point", "position": list(self.position), "intensity": list(self.intensity)}


@dataclass(frozen=True)
class Scene:
    """A whole scene in world space: what the renderer loads and the view sampler looks at."""

    name: str
    split: str
    objects: list[SceneObject]
    cameras: list[CameraSpec] = field(default_factory=list)
    light: PointLight | None = None
    source: str = ""
    """Where the scene came from: a recipe path or a built-in generator."""

    @property
    def triangles(self) -> int:
        return sum(len(o.faces) for o in self.objects)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) world-space bounding box of all objects."""
        v = np.concatenate([o.vertices for o in self.objects])
        return np.stack([v.min(0), v.max(0)])
