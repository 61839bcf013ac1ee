"""Pinhole cameras in our convention (OpenCV: x right, y down, z forward), as pure numpy.

`to_world` maps camera-space points to world space; `K` maps a camera-space point Ps to the pixel
centre it lies on: K @ Ps / Ps.z = (col + 0.5, row + 0.5, 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Mitsuba's camera space has +x towards image left and +y up: flip both of ours.
OPENCV_TO_MITSUBA = np.diag([-1.0, -1.0, 1.0, 1.0])


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: pose, horizontal field of view and image size."""

    to_world: np.ndarray
    """(4, 4) float64 camera-to-world, OpenCV camera axes."""
    fov_deg: float
    """Horizontal field of view, degrees."""
    width: int
    height: int

    @property
    def origin(self) -> np.ndarray:
        return self.to_world[:3, 3]

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) camera-to-world rotation; its columns are the camera axes in world space."""
        return self.to_world[:3, :3]

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics for square pixels."""
        f = 0.5 * self.width / np.tan(np.radians(self.fov_deg) / 2)
        return np.array([[f, 0, self.width / 2], [0, f, self.height / 2], [0, 0, 1.0]])

    def mitsuba_to_world(self) -> np.ndarray:
        """(4, 4) to_world for a Mitsuba `perspective` sensor showing the same image."""
        return self.to_world @ OPENCV_TO_MITSUBA

    def to_json(self) -> dict:
        return {
            "to_world": self.to_world.tolist(),
            "fov_deg": self.fov_deg,
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
            "convention": "opencv: x right, y down, z forward; world +Y up",
        }

    @staticmethod
    def from_json(d: dict) -> Camera:
        return Camera(np.array(d["to_world"], float), d["fov_deg"], d["width"], d["height"])


def look_at(origin, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(4, 4) camera-to-world for a camera at `origin` looking at `target`, image-up along `up`."""
    origin, target, up = (np.asarray(v, float) for v in (origin, target, up))
    z = target - origin
    if np.linalg.norm(z) == 0:
        raise ValueError(f"camera target equals its origin {origin.tolist()}")
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError(f"camera up {up.tolist()} is parallel to the view direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, origin
    return m


def project(K: np.ndarray, Ps: np.ndarray) -> np.ndarray:
    """Pixel coordinates (..., 2) (col, row; centres at +0.5) of camera-space points (..., 3)."""
    q = Ps @ K.T
    return q[..., :2] / q[..., 2:3]
