"""A dsgen Scene as a Mitsuba scene, plus the table from Mitsuba shapes to our object indices."""

from __future__ import annotations

from contextlib import contextmanager

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.camera import Camera
from dsgen.render import jit
from dsgen.render.film import pixel_centre_rays
from dsgen.render.materials import AssetTextures
from dsgen.scene.model import Scene, SceneObject


def _mesh(o: SceneObject) -> mi.Mesh:
    """A Mitsuba mesh of an object: flat shaded (shading normal = geometric normal) unless it
    has vertex normals, which Mitsuba interpolates; with its UVs where it has them."""
    smooth, textured = o.normals is not None, o.uv is not None
    mesh = mi.Mesh(
        o.name,
        len(o.vertices),
        len(o.faces),
        has_vertex_normals=smooth,
        has_vertex_texcoords=textured,
    )
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.asarray(o.vertices, np.float32).ravel())
    params["faces"] = mi.UInt32(np.asarray(o.faces, np.uint32).ravel())
    if smooth:
        params["vertex_normals"] = mi.Float(np.asarray(o.normals, np.float32).ravel())
    if textured:
        params["vertex_texcoords"] = mi.Float(np.asarray(o.uv, np.float32).ravel())
    params.update()
    return mesh


class RenderScene:
    """A loaded Mitsuba scene and, per intersected shape, the index of the dsgen object it is."""

    def __init__(self, scene: Scene):
        self.source = scene
        shapes = {f"obj{i:05d}": _mesh(o) for i, o in enumerate(scene.objects)}
        # Embree's fast mode lets rays through shared triangle edges. Pixel-centre rays hit such
        # edges exactly (a floor quad's diagonal), and so do thin-lens rays converging on them,
        # so every ray uses the robust mode (about 25 % slower).
        self.mi_scene = mi.load_dict(
            {"type": "scene", "embree_use_robust_intersections": True, **shapes}
        )
        ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]) for s in shapes.values()]
        table = np.zeros(max(ids) + 1, np.uint32)
        table[ids] = np.arange(len(ids), dtype=np.uint32)
        self.object_of_shape = mi.UInt32(table)
        self.rest_origins = np.array([o.vertices.min(0) for o in scene.objects], np.float64)
        self.origins = mi.Point3f(self.rest_origins.astype(np.float32).T)
        """Per-object bounding-box minimum, the origin of its box-mapped texture coordinates."""
        self.probe = RayProbe(self.mi_scene)
        textured = any(o.texture_mode == "asset" for o in scene.objects)
        self.assets = AssetTextures(scene.objects) if textured else None
        """The asset textures of the scene's objects (None: no object uses one)."""
        self._keys = [f"{k}.vertex_positions" for k in shapes]

    @contextmanager
    def displaced(self):
        """Context in which `move(offsets)` translates objects; they are back at rest after it."""
        rest = {}
        params = mi.traverse(self.mi_scene)  # only motion blur moves meshes

        def move(offsets: dict[int, np.ndarray]) -> mi.Point3f:
            """Translate object k by offsets[k] (world, metres) from rest; new texture origins."""
            for k, offset in offsets.items():
                key = self._keys[k]
                if k not in rest:
                    rest[k] = np.array(params[key], np.float32)
                moved = rest[k].reshape(-1, 3) + np.asarray(offset, np.float32)
                params[key] = mi.Float(moved.ravel())
            params.update()
            self.probe.forget()
            origins = self.rest_origins.copy()
            for k, offset in offsets.items():
                origins[k] += offset
            return mi.Point3f(origins.astype(np.float32).T)

        try:
            yield move
        finally:
            for k, positions in rest.items():
                params[self._keys[k]] = mi.Float(positions)
            if rest:
                params.update()
                self.probe.forget()

    def object_index(self, si: mi.SurfaceInteraction3f) -> mi.UInt32:
        """The dsgen object index of each hit (0 where nothing was hit; mask those)."""
        return dr.gather(mi.UInt32, self.object_of_shape, dr.reinterpret_array(mi.UInt32, si.shape))


class RayProbe:
    """Low-resolution ray casts that judge a candidate view and light before a full render."""

    def __init__(self, mi_scene: mi.Scene, size: int = 32):
        self.mi_scene = mi_scene
        self.size = size
        self._last: tuple[Camera, mi.Ray3f, mi.SurfaceInteraction3f] | None = None

    def _cast(self, camera: Camera) -> tuple[mi.Ray3f, mi.SurfaceInteraction3f]:
        """The probe's rays and hits for `camera`; the last camera's are kept, since a view's
        coverage test and all its light tries probe the same camera."""
        if self._last is not None and self._last[0] is camera:
            return self._last[1:]
        small = Camera(
            camera.to_world,
            camera.fov_deg,
            self.size,
            max(1, self.size * camera.height // camera.width),
        )
        ray = pixel_centre_rays(small)
        si = self.mi_scene.ray_intersect(ray, mi.RayFlags.All, True)
        dr.eval(ray, si)  # traced once here, not again inside each later probe's kernel
        self._last = (camera, ray, si)
        return ray, si

    def forget(self) -> None:
        """Drop the kept cast: the scene's geometry moved."""
        self._last = None

    def view(self, camera: Camera) -> tuple[float, float]:
        ray, si = self._cast(camera)
        hit = si.is_valid()
        back = hit & (dr.dot(si.n, ray.d) > 0)
        hits, backs = int(dr.count(hit)[0]), int(dr.count(back)[0])
        return hits / dr.width(hit), backs / max(hits, 1)

    def lit(self, camera: Camera, position: tuple[float, float, float]) -> float:
        ray, si = self._cast(camera)
        hit = si.is_valid()
        light = jit.point(position)
        n = dr.select(dr.dot(si.n, ray.d) > 0, -si.n, si.n)
        facing = hit & (dr.dot(n, light - si.p) > 0)
        lit = facing & ~self.mi_scene.ray_test(si.spawn_ray_to(light), True, facing)
        return int(dr.count(lit)[0]) / max(int(dr.count(hit)[0]), 1)
