"""The Mitsuba sensor that shows exactly a dsgen camera's image: for cross-checks and benchmarks
against Mitsuba's own integrators (dsgen's references use `render/estimate.py`)."""

from __future__ import annotations

import mitsuba as mi

from dsgen.camera import Camera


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
