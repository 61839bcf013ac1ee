"""Mesh import (OBJ + MTL, PLY, STL, glTF / GLB, OFF via trimesh; Mitsuba XML via Mitsuba) into
SceneObjects: positions and faces, and what an asset brings: vertex normals, UVs, a base-colour
texture and its material."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from dsgen.scene import normals as smoothing
from dsgen.scene.model import AssetTexture, Material, SceneError, SceneObject, triple
from dsgen.scene.textures import srgb_to_linear

TRIMESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
NORMAL_MODES = ("file", "smooth", "flat")
"""Shading normals: the file's vertex normals (flat where it has none), smooth ones computed
with a crease angle, or flat (the geometric normal)."""
MATERIAL_MODES = ("random", "asset")


@dataclass(frozen=True)
class Import:
    """How a recipe's mesh entry turns a file into objects."""

    material: Material | str = "random"
    """A fixed Material, "random" (sampled per view) or "asset" (the file's own)."""
    texture: str | None = None
    """One of model.TEXTURE_MODES; None: "random" with material = "random", the asset's own
    with material = "asset" (where it has one, else "none"), "none" with a fixed table."""
    normals: str = "file"
    """One of NORMAL_MODES."""
    crease: float = smoothing.CREASE_DEG
    """Crease angle of normals = "smooth", degrees."""


@dataclass(frozen=True)
class Part:
    """One geometry of a file as read: what `finish` turns into a SceneObject."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    uv: np.ndarray | None = None
    texture: AssetTexture | None = None
    material: Material | None = None
    """The file's material mapped to Phong (None: the file has none), its rdiff the multiplier
    of the texture where there is one."""
    untextured: tuple[float, float, float] | None = None
    """The material's rdiff where its texture is not used (OBJ: Kd)."""


def _check(name: str, vertices: np.ndarray, faces: np.ndarray, where: str) -> None:
    if not np.all(np.isfinite(vertices)):
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise SceneError(f"{where}: mesh {name!r} has {bad} non-finite vertices")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise SceneError(f"{where}: mesh {name!r} has face indices outside its vertices")


def conserving(rdiff, rspec, rgloss: float) -> Material:
    """A Phong material from an asset's colours, scaled down where Rdiff + Rspec > 1 in a
    channel (many files have Kd 0.64 with Ks 0.5), so that it conserves energy."""
    rdiff, rspec = np.clip(np.asarray(rdiff, float), 0, 1), np.clip(np.asarray(rspec, float), 0, 1)
    scale = np.minimum(1.0, 1.0 / np.maximum(rdiff + rspec, 1e-12))
    rdiff, rspec = rdiff * scale, rspec * scale
    return Material(triple(rdiff), triple(rspec), float(max(rgloss, 0.0)))


def phong_of_pbr(base, metallic: float, roughness: float) -> Material:
    """glTF metallic-roughness as Phong: Rdiff = base (1 - metallic), Rspec = 0.04 (1 -
    metallic) + base metallic (the F0 of glTF's BRDF), Rgloss = 2 / alpha^2 - 2 with alpha =
    roughness^2 (the Phong exponent whose lobe matches a Beckmann / GGX width alpha), in
    [1, 10000]."""
    base = np.asarray(base, float)[:3]
    alpha = max(float(roughness) ** 2, 1e-2)
    rgloss = float(np.clip(2.0 / alpha**2 - 2.0, 1.0, 1e4))
    return conserving(base * (1 - metallic), 0.04 * (1 - metallic) + base * metallic, rgloss)


def _mtl_maps(path: Path) -> dict[str, Path]:
    """map_Kd file of each material of an OBJ's MTL files (to name and hash the texture)."""
    out: dict[str, Path] = {}
    if path.suffix.lower() != ".obj":
        return out
    for line in path.read_text(errors="replace").splitlines():
        if line.startswith("mtllib "):
            mtl = path.parent / line.split(maxsplit=1)[1].strip()
            if mtl.is_file():
                name = None
                for entry in mtl.read_text(errors="replace").splitlines():
                    words = entry.strip().split(maxsplit=1)
                    if words and words[0] == "newmtl" and len(words) > 1:
                        name = words[1].strip()
                    elif words and words[0] == "map_Kd" and len(words) > 1 and name:
                        out[name] = mtl.parent / words[1].strip().split()[-1]
    return out


def _texture(image, where: str, name: str, maps: dict[str, Path]) -> AssetTexture:
    """An image from trimesh (PIL) as a linear float32 AssetTexture named by its file."""
    pixels = np.asarray(image.convert("RGB"), np.uint8)
    path = maps.get(name)
    if path is not None and path.is_file():
        return AssetTexture(
            srgb_to_linear(pixels.astype(np.float32) / 255.0).astype(np.float32),
            str(path),
            hashlib.sha256(path.read_bytes()).hexdigest(),
        )
    return AssetTexture(  # embedded (GLB): named by the asset, hashed by its pixels
        srgb_to_linear(pixels.astype(np.float32) / 255.0).astype(np.float32),
        f"{where}#{name}",
        hashlib.sha256(pixels.tobytes()).hexdigest(),
    )


def _part(
    mesh: trimesh.Trimesh, transform: np.ndarray, name: str, where: str, maps: dict[str, Path]
) -> Part:
    """What one trimesh geometry holds, placed by its node's `transform`."""
    v = trimesh.transform_points(np.asarray(mesh.vertices, dtype=np.float64), transform)
    f = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    _check(name, v, f, where)
    normals = None
    if "vertex_normals" in mesh._cache:  # trimesh caches the file's normals (else computes)
        linear = np.linalg.inv(transform[:3, :3]).T  # normals transform by the inverse transpose
        normals = np.asarray(mesh.vertex_normals, np.float64) @ linear.T
    uv, texture, material, untextured = None, None, None, None
    visual = mesh.visual
    if isinstance(visual, trimesh.visual.TextureVisuals):
        if visual.uv is not None and len(visual.uv) == len(v):
            uv = np.asarray(visual.uv, np.float64)
        m = visual.material
        if isinstance(m, trimesh.visual.material.PBRMaterial):
            base = np.asarray(m.baseColorFactor if m.baseColorFactor is not None else 255, float)
            base = np.broadcast_to(base, 4)[:3] / (255.0 if base.max() > 1 else 1.0)
            material = phong_of_pbr(
                base,
                1.0 if m.metallicFactor is None else float(m.metallicFactor),
                1.0 if m.roughnessFactor is None else float(m.roughnessFactor),
            )
            image = m.baseColorTexture
            untextured = material.rdiff  # glTF: base colour = factor x texture
        elif isinstance(m, trimesh.visual.material.SimpleMaterial):
            material = conserving(
                np.asarray(m.diffuse, float)[:3] / 255.0,
                np.asarray(m.specular, float)[:3] / 255.0,
                float(m.glossiness or 1.0),
            )
            image = m.image
            if image is not None:  # map_Kd is the colour: Blender's importer ignores Kd then
                untextured = material.rdiff
                rdiff = triple(1 - c for c in material.rspec)
                material = dataclasses.replace(material, rdiff=rdiff)
        else:
            image = None
        if image is not None:
            texture = _texture(image, where, getattr(m, "name", "") or name, maps)
    return Part(name, v, f, normals, uv, texture, material, untextured)


def finish(part: Part, how: Import, where: str) -> SceneObject:
    """A SceneObject from a file's part as the recipe asks: normals, material and texture."""
    v, f, n, uv = part.vertices, part.faces, part.normals, part.uv
    if how.normals == "flat" or (how.normals == "file" and n is None):
        n = None
    elif how.normals == "smooth":
        f, n, source = smoothing.smooth(v, f, how.crease)
        v, uv = v[source], None if uv is None else uv[source]
    else:
        if n is None:  # "file" without the file's normals is flat, above
            raise SceneError(f"{where}: normals must be one of {NORMAL_MODES}, got {how.normals!r}")
        length = np.linalg.norm(n, axis=1, keepdims=True)
        if not np.all(length > 0) or not np.all(np.isfinite(n)):
            raise SceneError(f"{where}: mesh {part.name!r} has zero or non-finite vertex normals")
        n = n / length
    material = how.material if isinstance(how.material, Material) else None
    texture_mode = how.texture or default_texture(how.material, part, uv)
    if how.material == "asset":
        material = part.material or Material((0.5, 0.5, 0.5), (0.0, 0.0, 0.0), 1.0)
        if texture_mode != "asset" and part.texture is not None and part.untextured is not None:
            material = dataclasses.replace(material, rdiff=part.untextured)
    if texture_mode == "asset" and (part.texture is None or uv is None):
        raise SceneError(
            f"{where}: mesh {part.name!r} has no base-colour texture with UVs; "
            'use texture = "random" or "none"'
        )
    texture = part.texture if texture_mode == "asset" else None
    return SceneObject(part.name, v, f, material, n, uv, texture, texture_mode)


def default_texture(material: Material | str, part: Part, uv) -> str:
    """The texture mode a mesh entry gets when it names none (see Import.texture)."""
    if material == "random":
        return "random"
    if material == "asset" and part.texture is not None and uv is not None:
        return "asset"
    return "none"


def from_trimeshes(
    meshes: list[trimesh.Trimesh], material: Material | None, where: str
) -> list[SceneObject]:
    """SceneObjects from generated trimesh meshes, one object each, dropping empty ones: curved
    parts (spheres, cylinders, cones, boulders, trunks) get smooth normals with creases at the
    crease angle; a mesh of hard edges only (a box) stays flat shaded."""
    objects = []
    for i, m in enumerate(meshes):
        v = np.asarray(m.vertices, dtype=np.float64)
        f = np.asarray(m.faces, dtype=np.int64).reshape(-1, 3)
        name = str(m.metadata.get("name", f"object_{i:03d}"))
        _check(name, v, f, where)
        if not len(f):
            continue
        faces, normals, source = smoothing.smooth(v, f)
        if smoothing.is_flat(v[source], faces, normals):
            objects.append(SceneObject(name, v, f, material))
        else:
            objects.append(SceneObject(name, v[source], faces, material, normals))
    return objects


def load_file(path: Path, how: Import = Import()) -> list[SceneObject]:
    """Objects of one mesh file; each geometry of a multi-part file is its own object."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"cannot read mesh '{path}': no such file")
    suffix = path.suffix.lower()
    if suffix == ".xml":
        parts = _load_mitsuba_xml(path)
    elif suffix in TRIMESH_SUFFIXES:
        parts = _load_trimesh(path)
    else:
        known = ", ".join(TRIMESH_SUFFIXES + (".xml",))
        raise SceneError(f"cannot read mesh '{path}': unknown format {suffix!r}; known: {known}")
    return [finish(p, how, str(path)) for p in parts if len(p.faces)]


def _load_trimesh(path: Path) -> list[Part]:
    try:
        loaded = trimesh.load(path, force="scene", process=False)
        assert isinstance(loaded, trimesh.Scene)  # force="scene"
        maps = _mtl_maps(path)
        parts: list[Part] = []
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            geom = loaded.geometry[geom_name]
            if isinstance(geom, trimesh.Trimesh):
                parts.append(_part(geom, transform, f"{path.stem}/{node}", str(path), maps))
    except SceneError:
        raise
    except Exception as e:  # trimesh raises many kinds of errors for broken files
        raise SceneError(f"cannot read mesh '{path}': {e}") from None
    if not parts:
        raise SceneError(f"cannot read mesh '{path}': it holds no triangle meshes")
    return parts


def _load_mitsuba_xml(path: Path) -> list[Part]:
    """Meshes of a Mitsuba scene file with their to_world applied: vertex normals, UVs and, for
    a `diffuse` BSDF with a `bitmap` reflectance, that texture (linear, as Mitsuba reads it)."""
    from dsgen import backend

    backend.variant()
    import mitsuba as mi

    try:
        scene = mi.load_file(str(path))
    except Exception as e:  # Mitsuba reports XML errors as RuntimeError with a long message
        raise SceneError(f"cannot read mesh '{path}': {str(e).splitlines()[0]}") from None
    parts: list[Part] = []
    for shape in scene.shapes():
        if not shape.is_mesh():
            continue
        params = mi.traverse(shape)
        name = shape.id() or f"shape_{len(parts)}"
        v = np.array(params["vertex_positions"], dtype=np.float64).reshape(-1, 3)
        f = np.array(params["faces"], dtype=np.int64).reshape(-1, 3)
        _check(name, v, f, str(path))
        n = (
            np.array(params["vertex_normals"], np.float64).reshape(-1, 3)
            if shape.has_vertex_normals()
            else None
        )
        uv = None
        if shape.has_vertex_texcoords():
            uv = np.array(params["vertex_texcoords"], np.float64).reshape(-1, 2)
            bsdf = mi.traverse(shape.bsdf())
            if "reflectance.to_uv" in bsdf.keys():  # the bitmap's own uv transform
                m = np.array(bsdf["reflectance.to_uv"].matrix, np.float64).reshape(3, 3)
                uv = uv @ m[:2, :2].T + m[:2, 2]
            uv[:, 1] = 1.0 - uv[:, 1]  # Mitsuba's v points down the image; ours up (OBJ)
        parts.append(
            Part(
                name,
                v,
                f,
                n if n is not None and len(n) == len(v) else None,
                uv,
                _bitmap(shape, path, name),
            )
        )
    if not parts:
        raise SceneError(f"cannot read mesh '{path}': it holds no meshes")
    return parts


def _bitmap(shape, path: Path, name: str) -> AssetTexture | None:
    """A diffuse BSDF's bitmap reflectance as linear RGB (an 8-bit bitmap is sRGB, as Mitsuba
    decodes it; a float one linear already), else None."""
    import mitsuba as mi

    params = mi.traverse(shape.bsdf())
    if "reflectance.data" not in params.keys():
        return None
    data = params["reflectance.data"]
    image = np.array(data, np.float32)[..., :3]
    if "u8" in type(data).__name__:
        image = srgb_to_linear(image / 255.0).astype(np.float32)
    return AssetTexture(image, f"{path}#{name}", hashlib.sha256(image.tobytes()).hexdigest())
