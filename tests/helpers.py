"""Test helpers: small analytic scenes, hand-made views, user recipes and tiny render configs."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import trimesh

from dsgen.scene.model import Scene, SceneObject


def box(size, center, name: str) -> SceneObject:
    """An axis-aligned box object (outward-wound triangles)."""
    m = trimesh.creation.box(size)
    m.apply_translation(center)
    return SceneObject(name, np.asarray(m.vertices, float), np.asarray(m.faces))


def floor_and_wall(d: float) -> Scene:
    """A large floor with its top at y = 0 and a tall wall whose face is the plane x = d."""
    return Scene(
        "floor_wall",
        "train",
        [
            box((400, 1, 400), (0, -0.5, 0), "floor"),
            box((1, 400, 400), (d + 0.5, 0, 0), "wall"),
        ],
    )


def open_plane() -> Scene:
    return Scene("plane", "train", [box((400, 1, 400), (0, -0.5, 0), "floor")])


def view_context(
    scene: Scene, camera, light, materials, spp: int, seed: int = 0, pool=None, sampler="sobol"
):
    """A ViewContext for one hand-made view: what the worker hands an effect's renderer."""
    from types import SimpleNamespace

    from dsgen.effects.base import ViewContext
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool

    rs = RenderScene(scene)
    textures = TexturePool(np.zeros((0, 1, 1, 3), np.float32) if pool is None else pool)
    table = MaterialTable(materials, rs.origins, textures, rs.assets)
    attributes = render_attributes(rs, camera, light, table)
    view = SimpleNamespace(camera=camera, light=light, materials=materials, seed=seed)
    return ViewContext(rs, view, table, attributes, spp, np.random.default_rng(seed), sampler)


def ground(size: float = 6.0) -> trimesh.Trimesh:
    """A slab whose top face is the plane y = 0."""
    m = trimesh.creation.box((size, 0.2, size))
    m.apply_translation([0, -0.1, 0])
    return m


def ball(radius: float, centre, subdivisions: int = 2) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions, radius)
    m.apply_translation(centre)
    return m


def write_recipe(folder, name: str, split: str, meshes: dict) -> Path:
    """A user recipe `<name>.toml` in `folder` listing mesh files written from trimesh meshes."""
    folder = Path(folder)
    lines = [f'name = "{name}"', f'split = "{split}"']
    for filename, mesh in meshes.items():
        mesh.export(folder / filename)
        lines += ["[[mesh]]", f'path = "{filename}"']
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def tiny(scenes, effect: str, **overrides):
    """A RenderConfig for tests: one 16 x 16 train view at 2 spp of `scenes`, no val or test."""
    from dsgen.pipeline.plan import RenderConfig

    scenes = tuple(map(str, scenes)) if isinstance(scenes, list | tuple) else (str(scenes),)
    base = {"views": 1, "test_views": 0, "val_fraction": 0.0, "res": 16, "spp": 2}
    return RenderConfig(effect=effect, scenes=scenes, **{**base, **overrides})


def ply_shapes(folder, objects, colours) -> dict:
    """Mitsuba shape dicts of dsgen objects as PLY files with diffuse BSDFs, for cross-checks
    against Mitsuba's own integrators."""
    shapes = {}
    for o, c in zip(objects, colours, strict=True):
        path = Path(folder) / f"{o.name}.ply"
        trimesh.Trimesh(o.vertices, o.faces, process=False).export(path)
        shapes[o.name] = {
            "type": "ply",
            "filename": str(path),
            "face_normals": True,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": c}},
        }
    return shapes


def crate_recipe(folder) -> Path:
    """A user recipe "aug" (train): a floor, a ball and a crate, as OBJ, PLY and STL files."""
    crate = box((0.8, 1.2, 0.7), (-1.0, 0.6, -0.4), "crate")
    meshes = {
        "floor.obj": ground(),
        "ball.ply": ball(0.6, [0.3, 0.6, 0.1], 3),
        "crate.stl": trimesh.Trimesh(crate.vertices, crate.faces),
    }
    return write_recipe(folder, "aug", "train", meshes)


def as_in_a_terminal() -> None:
    """SIGINT as a terminal's foreground command has it: a test run that was itself started in
    the background of a script (`cmd &`) has SIGINT ignored, and a child keeps that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
