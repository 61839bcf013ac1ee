"""Motion blur (paper Sec. 5): objects translate parallel to the image plane during the exposure.

Mitsuba 3 has no animated transforms, so the reference averages renders at `times` shutter
instants (stratified, jittered), moving the meshes through `mi.traverse` in between. An object
with displacement D over the exposure sits at rest + (t - 1/2) D at time t in [0, 1], so the
attribute pass at rest is the mid-shutter G-buffer. F at a pixel on a moving object: the image
motion over the exposure, f_px * (R^T D)_xy / Ds, as (direction mod pi, length in pixels); the
blur of a box shutter is symmetric in time, hence a direction in [0, pi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsgen.effects.base import EffectOutput, EffectSpec, Range, ViewContext


@dataclass(frozen=True)
class MBParams:
    moving: Range = Range(0.2, 0.6)
    """Per view, the share of the visible objects that move."""
    length: Range = Range(0.0, 16.0)
    """Per moving object, its streak length in pixels at its median depth."""
    times: int = 32
    """Shutter-time samples; the reference's spp are spread over them."""
    movers: str = "random"
    """'random', or comma-separated object names that move in every view."""

    def __post_init__(self):
        if not (0 <= self.moving.lo and self.moving.hi <= 1):
            raise ValueError(f"moving must be a share in [0, 1], got {self.moving.to_json()}")
        if self.length.lo < 0:
            raise ValueError(f"length must be >= 0 pixels, got {self.length.lo}")
        if self.times < 1:
            raise ValueError(f"times must be >= 1, got {self.times}")


def choose_motion(params: MBParams, ctx: ViewContext) -> dict[int, np.ndarray]:
    """World displacement over the exposure (3,) per moving object index."""
    obj, Ds = ctx.attributes["object"], ctx.attributes["Ds"][..., 0]
    visible = np.unique(obj[obj >= 0])
    movers: np.ndarray | list[int]
    if params.movers == "random":
        share = params.moving.sample(ctx.rng)
        movers = visible[ctx.rng.random(len(visible)) < share]
    else:
        names = {n.strip() for n in params.movers.split(",")}
        movers = [k for k, o in enumerate(ctx.rs.source.objects) if o.name in names]
    camera = ctx.view.camera
    motion = {}
    for k in movers:
        depth = Ds[obj == k]
        z = float(np.median(depth)) if depth.size else float(np.linalg.norm(camera.origin))
        phi = ctx.rng.uniform(0, 2 * np.pi)
        metres = params.length.sample(ctx.rng) * z / camera.K[0, 0]
        in_camera = np.array([np.cos(phi), np.sin(phi), 0.0]) * metres
        motion[int(k)] = camera.rotation @ in_camera
    return motion


def flow(attributes: dict[str, np.ndarray], motion: dict[int, np.ndarray], camera) -> np.ndarray:
    """F: (H, W, 2) float32 (direction in [0, pi), length in pixels) of each pixel's surface."""
    obj, Ds = attributes["object"], attributes["Ds"][..., 0]
    dx, dy = np.zeros(obj.shape), np.zeros(obj.shape)
    for k, D in motion.items():
        m = obj == k
        d_cam = camera.rotation.T @ D
        dx[m] = camera.K[0, 0] * d_cam[0] / Ds[m]
        dy[m] = camera.K[1, 1] * d_cam[1] / Ds[m]
    angle = np.mod(np.arctan2(dy, dx), np.pi)
    angle = np.where(angle >= np.pi, 0.0, angle)  # float rounding of mod
    return np.stack([angle, np.hypot(dx, dy)], axis=-1).astype(np.float32)


def make_renderer(params: MBParams):
    from dsgen.render.estimate import estimate
    from dsgen.render.shading import shade

    def render(ctx: ViewContext) -> EffectOutput:
        motion = choose_motion(params, ctx)
        times = min(params.times, ctx.spp)
        per_time = [ctx.spp // times + (i < ctx.spp % times) for i in range(times)]
        shutter = (np.arange(times) + ctx.rng.random(times)) / times
        total: np.ndarray | float = 0.0
        with ctx.rs.displaced() as move:
            for i, (t, spp) in enumerate(zip(shutter, per_time, strict=True)):
                origins = move({k: (t - 0.5) * D for k, D in motion.items()})
                radiance = shade(ctx.rs, ctx.table.moved(origins), ctx.view.light)
                # Direct light through a pixel centre has no random part: all of an instant's
                # spp samples are the same value, so one stands for them.
                seed = ctx.view.seed + 7919 * i
                image = estimate(ctx.view.camera, ctx.rs.mi_scene, radiance, 1, seed)
                total = total + spp * image
        F = flow(ctx.attributes, motion, ctx.view.camera)
        names = [ctx.rs.source.objects[k].name for k in motion]
        info = {
            "movers": names,
            "displacement_m": [D.tolist() for D in motion.values()],
            "shutter_times": shutter.tolist(),
        }
        assert isinstance(total, np.ndarray)  # a sum over times >= 1 instants
        return EffectOutput((total / ctx.spp).astype(np.float32), {"F": F}, info)

    return render


SPEC = EffectSpec(
    name="mb",
    description="motion blur: objects moving parallel to the image plane, shutter samples",
    inputs=("F", "L", "Ds"),
    reference="RGB",
    mono=True,
    params=MBParams,
    make_renderer=make_renderer,
    sampled=False,
    texture_prob=1.0,
    fills=("F",),
)
