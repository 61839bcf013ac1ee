"""Scene recipes: TOML files naming a generator or mesh files, optional cameras and a light.

Coordinates in a recipe are in its own axes (`up_axis = "y"` or `"z"`); loading converts them to
dsgen's world space (+Y up, metres).
"""

from __future__ import annotations

import hashlib
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dsgen import builtin
from dsgen.scene.meshes import MATERIAL_MODES, NORMAL_MODES, Import
from dsgen.scene.model import (
    TEXTURE_MODES,
    CameraSpec,
    Material,
    PointLight,
    Scene,
    SceneError,
    SceneObject,
    triple,
)
from dsgen.scene.normals import CREASE_DEG
from dsgen.seeds import scene_key

SCENE_SPLITS = ("train", "test")
"""A recipe's split: its views go to train and val, or to test."""
# Z-up (Blender) to Y-up: a -90 degree rotation about x, (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


@dataclass(frozen=True)
class MeshEntry:
    """A mesh file of a recipe (path relative to the recipe, or inside an installed package) and
    how it is imported: normals, material, texture."""

    path: Path
    how: Import = Import()


@dataclass(frozen=True)
class Recipe:
    """A parsed recipe: either `generator` (built-in procedural scene) or `meshes`."""

    name: str
    split: str
    path: Path
    generator: str | None = None
    seed: int = 0
    meshes: list[MeshEntry] = field(default_factory=list)
    cameras: list[CameraSpec] = field(default_factory=list)
    light: PointLight | None = None
    up_axis: str = "y"


def builtin_dir() -> Path:
    """The folder of built-in recipes: $DSGEN_SCENES, else the installed package's (the
    repository's `scenes/`)."""
    env = os.environ.get("DSGEN_SCENES")
    if env and not Path(env).is_dir():
        raise SceneError(f"DSGEN_SCENES '{env}' is not a folder of scene recipes")
    return Path(env) if env else builtin.scenes()


def builtin_recipes() -> dict[str, Recipe]:
    """Built-in recipes by name, train scenes first."""
    recipes = [parse(p) for p in sorted(builtin_dir().glob("*.toml"))]
    recipes.sort(key=lambda r: (SCENE_SPLITS.index(r.split), r.name))
    return {r.name: r for r in recipes}


def _vec3(value, what: str) -> tuple[float, float, float]:
    a = np.asarray(value, dtype=float) if isinstance(value, list) else None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SceneError(f"{what} must be a list of 3 finite numbers, got {value!r}")
    return triple(a)


def _material(d: dict, where: str) -> Material:
    allowed = {"rdiff", "rspec", "rgloss", "rscatt"}
    if unknown := set(d) - allowed:
        raise SceneError(
            f"{where}: unknown material keys {sorted(unknown)}; known: {sorted(allowed)}"
        )
    rgloss = d.get("rgloss", 1.0)
    if not isinstance(rgloss, int | float) or rgloss < 0:
        raise SceneError(f"{where}: rgloss must be a number >= 0, got {rgloss!r}")
    return Material(
        rdiff=_vec3(d.get("rdiff", [0.5, 0.5, 0.5]), f"{where}.rdiff"),
        rspec=_vec3(d.get("rspec", [0.0, 0.0, 0.0]), f"{where}.rspec"),
        rgloss=float(rgloss),
        rscatt=_vec3(d.get("rscatt", [0.01, 0.01, 0.01]), f"{where}.rscatt"),
    )


def parse(path: Path) -> Recipe:
    """Read and validate one recipe file (no meshes are loaded yet)."""
    path = Path(path)
    d = _read(path)
    split = d.get("split", "test")
    if split not in SCENE_SPLITS:
        raise SceneError(f"{path}: split must be one of {SCENE_SPLITS}, got {split!r}")
    up_axis = d.get("up_axis", "y")
    if up_axis not in ("y", "z"):
        raise SceneError(f"{path}: up_axis must be 'y' or 'z', got {up_axis!r}")
    if ("generator" in d) == ("mesh" in d):
        raise SceneError(f"{path}: a recipe needs exactly one of 'generator' or [[mesh]] entries")
    return Recipe(
        name=d.get("name", path.stem),
        split=split,
        path=path,
        generator=d.get("generator"),
        seed=int(d.get("seed", 0)),
        meshes=[_mesh(m, path, i) for i, m in enumerate(d.get("mesh", []))],
        cameras=[_camera(c, path, i, up_axis) for i, c in enumerate(d.get("camera", []))],
        light=_light(d["light"], path) if "light" in d else None,
        up_axis=up_axis,
    )


RECIPE_KEYS = ("name", "split", "generator", "seed", "mesh", "camera", "light", "up_axis")


def _read(path: Path) -> dict:
    """The recipe's TOML table, its top-level keys checked."""
    try:
        d = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise SceneError(f"cannot read scene recipe '{path}': {e}") from None
    if unknown := set(d) - set(RECIPE_KEYS):
        raise SceneError(f"{path}: unknown keys {sorted(unknown)}; known: {sorted(RECIPE_KEYS)}")
    return d


MESH_KEYS = ("path", "package", "material", "texture", "normals", "crease")


def _mesh(m: dict, path: Path, i: int) -> MeshEntry:
    """A [[mesh]] entry: its file relative to the recipe's folder, or to an installed Python
    package's (`package = "pybullet_data"`), and how to import it."""
    where = f"{path}: mesh {i}"
    if unknown := set(m) - set(MESH_KEYS):
        raise SceneError(f"{where}: unknown keys {sorted(unknown)}; known: {sorted(MESH_KEYS)}")
    if "path" not in m:
        raise SceneError(f"{where} has no 'path'")
    folder = _package_folder(m["package"], where) if "package" in m else path.parent
    material = m.get("material", "random")
    if isinstance(material, dict):
        material = _material(material, f"{where} material")
    elif material not in MATERIAL_MODES:
        raise SceneError(
            f"{where}: material must be a table or one of {MATERIAL_MODES}, got {material!r}"
        )
    choices = {"texture": TEXTURE_MODES, "normals": NORMAL_MODES}
    for key, known in choices.items():
        if key in m and m[key] not in known:
            raise SceneError(f"{where}: {key} must be one of {known}, got {m[key]!r}")
    crease = m.get("crease", CREASE_DEG)
    if not isinstance(crease, int | float) or not 0 <= crease <= 180:
        raise SceneError(f"{where}: crease must be in [0, 180] degrees, got {crease!r}")
    how = Import(material, m.get("texture"), m.get("normals", "file"), float(crease))
    return MeshEntry(folder / m["path"], how)


def _package_folder(name: str, where: str) -> Path:
    """The folder of an installed Python package (data packages such as pybullet_data)."""
    import importlib.util

    spec = importlib.util.find_spec(name) if isinstance(name, str) and name else None
    if spec is None or not spec.submodule_search_locations:
        raise SceneError(f"{where}: package {name!r} is not installed (pip install {name})")
    return Path(list(spec.submodule_search_locations)[0])


def _camera(c: dict, path: Path, i: int, up_axis: str) -> CameraSpec:
    """A [[camera]] entry, in the recipe's axes (load turns it to world space)."""
    fov = c.get("fov", 50.0)
    if not isinstance(fov, int | float) or not 0 < fov < 180:
        raise SceneError(f"{path}: camera {i} fov must be in (0, 180) degrees, got {fov!r}")
    up = c.get("up", [0.0, 1.0, 0.0] if up_axis == "y" else [0.0, 0.0, 1.0])
    return CameraSpec(
        _vec3(c.get("origin"), f"{path}: camera {i} origin"),
        _vec3(c.get("target"), f"{path}: camera {i} target"),
        _vec3(up, f"{path}: camera {i} up"),
        float(fov),
    )


def _light(d: dict, path: Path) -> PointLight:
    """The [light] table: a point light's position and intensity."""
    return PointLight(
        _vec3(d.get("position"), f"{path}: light position"),
        _vec3(d.get("intensity", [20.0, 20.0, 20.0]), f"{path}: light intensity"),
    )


def provenance(name: str, path: Path, scene: Scene | None = None) -> dict:
    """How a sample names its recipe, the same on every machine: its name, its path relative to
    the built-in scenes folder (a user's recipe: the path as given) and the file's sha256 (None
    only for a data set upgraded from format 1 whose recipe file is gone); with the loaded
    `scene`, the asset textures its objects use (file name and sha256, by object)."""
    path = Path(path)
    try:
        shown = path.resolve().relative_to(builtin_dir().resolve()).as_posix()
    except ValueError:
        shown = path.as_posix()
    digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    out: dict[str, Any] = {"name": name, "path": shown, "sha256": digest}
    textures = {
        o.name: {"file": Path(o.asset_texture().path).name, "sha256": o.asset_texture().sha256}
        for o in (scene.objects if scene else [])
        if o.texture_mode == "asset"
    }
    if textures:
        out["textures"] = textures
    return out


def _to_world(recipe: Recipe, points) -> tuple[float, float, float]:
    p = np.asarray(points, float)
    return tuple((Z_UP_TO_Y_UP @ p).tolist()) if recipe.up_axis == "z" else tuple(p.tolist())


MAX_EXTENT = 1e5
"""Metres; a scene larger than this is a unit mistake (millimetres read as metres)."""


def check_extent(recipe: Recipe, objects: list[SceneObject]) -> None:
    """Refuse a scene without surface area or with an absurd size, naming the recipe."""
    area = 0.0
    for o in objects:
        v = o.vertices[o.faces]
        area += 0.5 * float(
            np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1).sum()
        )
    if not area > 1e-8:
        raise SceneError(f"scene {recipe.name!r} ({recipe.path}) has zero surface area")
    points = np.concatenate([o.vertices for o in objects])
    extent = float((points.max(0) - points.min(0)).max())
    if extent > MAX_EXTENT:
        raise SceneError(
            f"scene {recipe.name!r} ({recipe.path}) spans {extent:.3g} m; expected at most "
            f"{MAX_EXTENT:g} m (scale is metres: a file in millimetres needs scaling)"
        )


def load(recipe: Recipe) -> Scene:
    """Build the world-space scene of a recipe: run its generator or import its meshes."""
    from dsgen.scene import meshes as mesh_io

    if recipe.generator:
        from dsgen.scene.generators import get_generator

        try:
            spec = get_generator(recipe.generator)
        except ValueError as e:
            raise SceneError(f"{recipe.path}: {e}") from None
        rng = np.random.default_rng([recipe.seed, scene_key(recipe.name)])
        objects = mesh_io.from_trimeshes(spec.build(rng), None, recipe.name)
    else:
        objects = []
        for entry in recipe.meshes:
            objects += mesh_io.load_file(entry.path, entry.how)
    if recipe.up_axis == "z":
        objects = [
            o.moved(
                o.vertices @ Z_UP_TO_Y_UP.T,
                None if o.normals is None else o.normals @ Z_UP_TO_Y_UP.T,
            )
            for o in objects
        ]
    if not objects or sum(len(o.faces) for o in objects) == 0:
        raise SceneError(f"scene {recipe.name!r} ({recipe.path}) has no triangles")
    check_extent(recipe, objects)
    cameras = [
        CameraSpec(
            _to_world(recipe, c.origin), _to_world(recipe, c.target), _to_world(recipe, c.up), c.fov
        )
        for c in recipe.cameras
    ]
    light = None
    if recipe.light:
        light = PointLight(_to_world(recipe, recipe.light.position), recipe.light.intensity)
    return Scene(recipe.name, recipe.split, objects, cameras, light, str(recipe.path))
