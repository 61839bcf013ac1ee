"""Analytic G-buffers for baseline tests: rays of a pinhole camera against infinite planes, as
a `Frame`, with no renderer (the nearest plane in front of each pixel is what it sees)."""

from __future__ import annotations

import numpy as np

from dsgen.assess.baselines.base import Frame
from dsgen.camera import Camera, look_at


def planes_frame(
    planes: list[tuple[tuple, tuple]],
    origin,
    target,
    size: int = 64,
    fov: float = 60.0,
    extra: dict | None = None,
    effect_params: dict | None = None,
    batch: int = 1,
) -> Frame:
    """A (batch, C, size, size) Frame of the planes [(point, outward normal)] in world space
    seen from `origin` towards `target`: Ps, Ns, Nw, Ds, Cw, mask, plus `extra` (H, W, C)
    arrays. Background (no plane hit in front) has zeros and mask 0."""
    cam = Camera(look_at(origin, target), fov, size, size)
    K, R, o = cam.K, cam.rotation, cam.origin
    j, i = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    d_cam = np.stack([(j - K[0, 2]) / K[0, 0], (i - K[1, 2]) / K[1, 1], np.ones_like(j)], -1)
    d = d_cam @ R.T
    t_best = np.full((size, size), np.inf)
    n_best = np.zeros((size, size, 3))
    for point, normal in planes:
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        denom = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((np.asarray(point, float) - o) @ n) / denom
        ok = (denom < 0) & (t > 0) & (t < t_best)
        t_best = np.where(ok, t, t_best)
        n_best = np.where(ok[..., None], n, n_best)
    hit = np.isfinite(t_best)
    t = np.where(hit, t_best, 0.0)
    Ps = d_cam * t[..., None]
    Nw = n_best
    arrays = {
        "Ps": Ps,
        "Ns": Nw @ R,
        "Nw": Nw,
        "Ds": Ps[..., 2:3],
        "Cw": np.where(hit[..., None], -d / np.linalg.norm(d, axis=-1, keepdims=True), 0.0),
        "mask": hit[..., None].astype(float),
        **(extra or {}),
    }
    arrays = {k: np.asarray(v, np.float32) for k, v in arrays.items()}
    meta = {"camera": cam.to_json(), "effect_view": {}}
    return Frame.of([(arrays, meta)] * batch, effect_params or {})
