"""One reusable Mitsuba perspective sensor per image size, moved per view (no kernel recompiles)."""

from __future__ import annotations

import mitsuba as mi

from dsgen.camera import Camera

_sensors: dict[tuple[int, int], tuple[mi.Sensor, mi.SceneParameters]] = {}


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
