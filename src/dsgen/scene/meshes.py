"""Mesh import (OBJ, PLY, STL, GLB via trimesh; Mitsuba XML via Mitsuba) into SceneObjects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from dsgen.scene.model import Material, SceneError, SceneObject

TRIMESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")


def _check(name: str, vertices: np.ndarray, faces: np.ndarray, where: str) -> None:
    if not np.all(np.isfinite(vertices)):
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise SceneError(f"{where}: mesh {name!r} has {bad} non-finite vertices")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise SceneError(f"{where}: mesh {name!r} has face indices outside its vertices")


def from_trimeshes(
    meshes: list[trimesh.Trimesh], material: Material | None, where: str
) -> list[SceneObject]:
    """SceneObjects from trimesh meshes, one object each, dropping empty ones."""
    objects = []
    for i, m in enumerate(meshes):
        v = np.asarray(m.vertices, dtype=np.float64)
        f = np.asarray(m.faces, dtype=np.int64).reshape(-1, 3)
        name = str(m.metadata.get("name", f"object_{i:03d}"))
        _check(name, v, f, where)
        if len(f):
            objects.append(SceneObject(name, v, f, material))
    return objects


def load_file(path: Path, material: Material | None) -> list[SceneObject]:
    """Objects of one mesh file; each geometry of a multi-part file is its own object."""

    path = Path(path)
    if not path.is_file():
        raise SceneError(f"cannot read mesh '{path}': no such file")
    suffix = path.suffix.lower()
    if suffix == ".xml":
        return _load_mitsuba_xml(path, material)
    if suffix not in TRIMESH_SUFFIXES:
        known = ", ".join(TRIMESH_SUFFIXES + (".xml",))
        raise SceneError(f"cannot read mesh '{path}': unknown format {suffix!r}; known: {known}")
    try:
        loaded = trimesh.load(path, force="scene", process=False)
        meshes = []
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            geom = loaded.geometry[geom_name]
            if isinstance(geom, trimesh.Trimesh):
                m = geom.copy()
                m.apply_transform(transform)
                m.metadata["name"] = f"{path.stem}/{node}"
                meshes.append(m)
    except Exception as e:  # trimesh raises many kinds of errors for broken files
        raise SceneError(f"cannot read mesh '{path}': {e}") from None
    if not meshes:
        raise SceneError(f"cannot read mesh '{path}': it holds no triangle meshes")
    return from_trimeshes(meshes, material, str(path))


def _load_mitsuba_xml(path: Path, material: Material | None) -> list[SceneObject]:
    """Meshes of a Mitsuba scene file, with their to_world applied."""
    from dsgen import backend

    backend.variant()
    import mitsuba as mi

    try:
        scene = mi.load_file(str(path))
    except Exception as e:  # Mitsuba reports XML errors as RuntimeError with a long message
        raise SceneError(f"cannot read mesh '{path}': {str(e).splitlines()[0]}") from None
    objects = []
    for shape in scene.shapes():
        if not shape.is_mesh():
            continue
        params = mi.traverse(shape)
        v = np.array(params["vertex_positions"], dtype=np.float64).reshape(-1, 3)
        f = np.array(params["faces"], dtype=np.int64).reshape(-1, 3)
        _check(shape.id(), v, f, str(path))
        objects.append(SceneObject(shape.id() or f"shape_{len(objects)}", v, f, material))
    if not objects:
        raise SceneError(f"cannot read mesh '{path}': it holds no meshes")
    return objects
