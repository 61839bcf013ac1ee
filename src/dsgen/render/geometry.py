"""A dsgen Scene as a Mitsuba scene, plus the table from Mitsuba shapes to our object indices."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.camera import Camera, pixel_rays
from dsgen.scene.model import Scene


def _mesh(name: str, vertices: np.ndarray, faces: np.ndarray) -> mi.Mesh:
    """A flat-shaded Mitsuba mesh (no vertex normals: shading normal = geometric normal)."""
    mesh = mi.Mesh(name, len(vertices), len(faces), has_vertex_normals=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.asarray(vertices, np.float32).ravel())
    params["faces"] = mi.UInt32(np.asarray(faces, np.uint32).ravel())
    params.update()
    return mesh


class RenderScene:
    """A loaded Mitsuba scene and, per intersected shape, the index of the dsgen object it is."""

    def __init__(self, scene: Scene):
        self.source = scene
        shapes = {
            f"obj{i:05d}": _mesh(o.name, o.vertices, o.faces) for i, o in enumerate(scene.objects)
        }
        self.mi_scene = mi.load_dict({"type": "scene", **shapes})
        ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]) for s in shapes.values()]
        table = np.zeros(max(ids) + 1, np.uint32)
        table[ids] = np.arange(len(ids), dtype=np.uint32)
        self.object_of_shape = mi.UInt32(table)
        self.origins = mi.Point3f(
            np.array([o.vertices.min(0) for o in scene.objects], np.float32).T
        )
        """Per-object bounding-box minimum, the origin of its box-mapped texture coordinates."""

    def object_index(self, si: mi.SurfaceInteraction3f) -> mi.UInt32:
        """The dsgen object index of each hit (0 where nothing was hit; mask those)."""
        return dr.gather(mi.UInt32, self.object_of_shape, dr.reinterpret_array(mi.UInt32, si.shape))

    def probe(self, camera: Camera, size: int = 32) -> tuple[float, float]:
        """(hit fraction, back-face fraction of hits) over a size x size grid of the view."""
        small = Camera(
            camera.to_world, camera.fov_deg, size, max(1, size * camera.height // camera.width)
        )
        d, o = pixel_rays(small)
        ray = mi.Ray3f(mi.Point3f(*(float(x) for x in o)), mi.Vector3f(d.T.astype(np.float32)))
        si = self.mi_scene.ray_intersect(ray)
        hit = si.is_valid()
        back = hit & (dr.dot(si.n, ray.d) > 0)
        hits, backs = int(dr.count(hit)[0]), int(dr.count(back)[0])
        return hits / dr.width(hit), backs / max(hits, 1)
