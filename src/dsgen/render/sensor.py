"""Cameras on the renderer side: pixel-centre rays, and one reusable Mitsuba sensor per image size.

Per-view values (pose, intrinsics) enter kernels as opaque variables, never as literals, so that a
new view reuses the compiled kernels instead of compiling new ones.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from dsgen.camera import Camera

_sensors: dict[tuple[int, int], tuple[mi.Sensor, mi.SceneParameters]] = {}


def camera_rays(camera: Camera) -> mi.Ray3f:
    """World-space unit rays through every pixel centre, row-major (H * W lanes)."""
    K = camera.K
    fx, fy, cx, cy = (dr.opaque(mi.Float, float(v)) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    idx = dr.arange(mi.UInt32, camera.width * camera.height)
    col, row = mi.Float(idx % camera.width), mi.Float(idx // camera.width)
    d = mi.Vector3f((col + 0.5 - cx) / fx, (row + 0.5 - cy) / fy, 1.0)
    R = mi.Matrix3f(camera.rotation.tolist())
    dr.make_opaque(R)
    origin = dr.opaque(mi.Point3f, [float(x) for x in camera.origin])
    return mi.Ray3f(origin, dr.normalize(R @ d))


def opaque_point(p) -> mi.Point3f:
    """A per-view point (a light position) as an opaque kernel input."""
    return dr.opaque(mi.Point3f, [float(x) for x in p])


def sensor_dict(camera: Camera, sampler: dict | None = None) -> dict:
    """A Mitsuba `perspective` sensor showing exactly `camera`'s image, with a box filter so that
    every sample stays in its own pixel."""
    return {
        "type": "perspective",
        "fov": camera.fov_deg,
        "fov_axis": "x",
        "near_clip": 1e-3,
        "to_world": mi.ScalarTransform4f(camera.mitsuba_to_world()),
        "film": {
            "type": "hdrfilm",
            "width": camera.width,
            "height": camera.height,
            "rfilter": {"type": "box"},
            "pixel_format": "rgb",
        },
        "sampler": sampler or {"type": "independent"},
    }


def sensor_for(camera: Camera) -> mi.Sensor:
    """The cached sensor for `camera`'s image size, moved to `camera`."""
    key = (camera.width, camera.height)
    if key not in _sensors:
        sensor = mi.load_dict(sensor_dict(camera))
        _sensors[key] = (sensor, mi.traverse(sensor))
    sensor, params = _sensors[key]
    params["to_world"] = mi.Transform4f(camera.mitsuba_to_world())
    params["x_fov"] = camera.fov_deg
    params.update()
    return sensor
