"""The AO baselines (GTAO, HBAO, SSAO) against closed forms and invariants on analytic planes,
and against the trivial baseline on rendered test scenes."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
import torch

from dsgen.assess.baselines import common, gtao, hbao, ssao
from dsgen.assess.baselines.base import Frame
from tests.effects.test_ao import ao_closed_form
from tests.screen import planes_frame

SPECS = [gtao.SPEC, hbao.SPEC, ssao.SPEC]
Z = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1)
CAMERA = ((-1.5, 2.0, 0.3), (0.7, 0.0, 0.0))  # above the floor, looking at the corner


pytestmark = pytest.mark.usefixtures("one_thread")


def floor_and_wall(wall_x: float, size: int = 64, **effect_params) -> Frame:
    """Floor y = 0 and the wall x = wall_x facing -x, seen from above towards the corner."""
    planes = [((0, 0, 0), (0, 1, 0)), ((wall_x, 0, 0), (-1, 0, 0))]
    return planes_frame(planes, *CAMERA, size=size, effect_params=effect_params)


def world(frame: Frame, name: str, point: bool) -> torch.Tensor:
    """(3, H, W) world-space Ps (point) or Ns of the frame's first view."""
    R, o = frame.to_world[0, :3, :3], frame.to_world[0, :3, 3]
    v = torch.einsum("ij,jhw->ihw", R, frame[name][0])
    return v + o[:, None, None] if point else v


def floor_pixels(frame: Frame, wall_x: float, radius: float = 1.0):
    """(H, W) bool floor pixels whose whole projected radius lies inside the image and which
    are not at the corner itself, and (H, W) their distance d' to the wall."""
    size = frame.shape[-1]
    dist = wall_x - world(frame, "Ps", True)[0]
    rs = radius * frame.K[0, 0, 0] / frame["Ps"][0, 2]
    x, y = common.pixel_centres(size, size)[0]
    fits = (x - rs > 0) & (x + rs < size) & (y - rs > 0) & (y + rs < size)
    floor = (world(frame, "Ns", False)[1] > 0.9) & frame.mask[0, 0]
    return floor & fits & (dist > 0.05), dist


def closed_form(dist: torch.Tensor, weighting: str, radius: float = 1.0) -> torch.Tensor:
    return torch.tensor([ao_closed_form(float(d), radius, weighting) for d in dist])


def shade(spec, frame: Frame, **overrides) -> torch.Tensor:
    with torch.no_grad():
        return spec.shade(frame, spec.params(**overrides))


def inner(pixels: torch.Tensor, spec) -> torch.Tensor:
    """(H, W) bool: the pixels whose whole footprint under the method's default denoise, a
    (2 blur + 1)^2 square, lies in `pixels` (H, W): what the blur cannot bring occlusion to."""
    r = spec.params().blur
    grown = torch.nn.functional.max_pool2d((~pixels)[None].float(), 2 * r + 1, 1, r)[0]
    return pixels & (grown == 0)


# --- exact cases ----------------------------------------------------------------------------


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
@pytest.mark.parametrize("origin", [(0.0, 1.5, 3.0), (1.0, 0.3, 2.0)])
def test_open_plane_is_unoccluded(spec, origin):
    """A single plane occludes nothing, seen obliquely or at grazing angles."""
    frame = planes_frame([((0, 0, 0), (0, 1, 0))], origin, (0, 0, 0), size=64)
    out = shade(spec, frame)
    assert frame.mask.any() and not frame.mask.all()  # some sky, some floor
    assert torch.all((out - 1).abs() < 1e-3), out.min()


@pytest.mark.heavy
@pytest.mark.parametrize("weighting", ["cosine", "uniform"])
def test_gtao_floor_by_wall_matches_closed_form(weighting):
    """A floor by a wall is a height field, GTAO's exact case: per pixel within 0.05, on average
    within 0.01 of the closed form. What is left comes from finite slices (16 directions per
    pixel, different at each pixel), 32 samples per side and samples snapped to pixels."""
    frame = floor_and_wall(1.0, weighting=weighting)
    pick, dist = floor_pixels(frame, 1.0)
    assert pick.sum() > 200
    expected = closed_form(dist[pick], weighting)
    assert expected.min() < 0.6  # the picked pixels see real occlusion
    err = shade(gtao.SPEC, frame, slices=16, steps=32)[0, 0][pick] - expected
    assert err.abs().max() < 0.05, err.abs().max()
    assert err.abs().mean() < 0.01, err.abs().mean()


def test_gtao_converges_with_steps():
    frame = floor_and_wall(1.0)
    pick, dist = floor_pixels(frame, 1.0)
    expected = closed_form(dist[pick], "cosine")
    errors = [
        (shade(gtao.SPEC, frame, slices=8, steps=n)[0, 0][pick] - expected).abs().mean()
        for n in (4, 8, 16, 32)
    ]
    assert all(a > 1.3 * b for a, b in pairwise(errors)), errors
    assert errors[-1] < 0.01


@pytest.mark.heavy
def test_hbao_converges_with_steps():
    """HBAO's attenuation keeps it off the closed form: compare it with 128 steps instead."""
    frame = floor_and_wall(1.0)
    pick, _ = floor_pixels(frame, 1.0)
    fine = shade(hbao.SPEC, frame, directions=8, steps=128)[0, 0][pick]
    errors = [
        (shade(hbao.SPEC, frame, directions=8, steps=n)[0, 0][pick] - fine).abs().mean()
        for n in (2, 4, 8, 16)
    ]
    assert all(a > 1.5 * b for a, b in pairwise(errors)), errors
    assert fine.min() < 0.7  # and it does see the wall


@pytest.mark.heavy
def test_hbao_is_uniform_horizon_ao_lightened_by_its_attenuation():
    """Unbiased and finely marched, HBAO's elevation integral is the solid-angle share of the
    hemisphere: the uniform closed form, which its 1 - r^2/R^2 attenuation only lightens
    (measured: 0.006 above it without the attenuation, 0.09 with it)."""
    frame = floor_and_wall(1.0)
    pick, dist = floor_pixels(frame, 1.0)
    gap = shade(hbao.SPEC, frame, directions=16, steps=64, angle_bias=0.0)[0, 0][pick]
    gap -= closed_form(dist[pick], "uniform")
    assert gap.min() > -0.01 and 0.05 < gap.mean() < 0.15, (gap.min(), gap.mean())


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_occlusion_fades_away_from_the_wall(spec):
    """Darkest in the corner, lighter further out, 1 beyond the radius (and the blur's)."""
    frame = floor_and_wall(1.6)
    pick, dist = floor_pixels(frame, 1.6)
    ao = shade(spec, frame)[0, 0]
    near = ao[pick & (dist < 0.3)].mean()
    mid = ao[pick & (dist > 0.5) & (dist < 0.9)].mean()
    assert near < mid - 0.03 < 0.97, (near, mid)
    assert torch.all(ao[inner(pick & (dist > 1.05), spec)] > 1 - 1e-5)  # float rounding only


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_no_occlusion_beyond_the_radius(spec):
    """With a radius shorter than any distance between the planes' visible points and the other
    plane, nothing occludes, nor does the blur bring occlusion there from further than its
    radius; with the default radius the same view is occluded."""
    frame = floor_and_wall(1.6)
    floor = world(frame, "Ns", False)[1] > 0.9
    P = world(frame, "Ps", True)
    gap = torch.where(floor, 1.6 - P[0], P[1])  # floor: to the wall; wall: to the floor
    far = inner(frame.mask[0, 0] & (gap > 0.3), spec)
    frame.effect_params["radius"] = 0.3
    assert torch.all(shade(spec, frame)[0, 0][far] > 1 - 1e-5)
    frame.effect_params["radius"] = 1.0
    assert shade(spec, frame)[0, 0][far].min() < 0.95


# --- invariants -----------------------------------------------------------------------------


def stack(frames: list[Frame]) -> Frame:
    """One batch of single-view frames."""
    buffers = {n: torch.cat([f.buffers[n] for f in frames]) for n in frames[0].buffers}
    K = torch.cat([f.K for f in frames])
    pose = torch.cat([f.to_world for f in frames])
    return Frame(buffers, K, pose, dict(frames[0].effect_params), [{} for _ in frames])


def views() -> list[Frame]:
    """Three different views with occlusion: a floor by a wall, the same with sky seen from low
    down, a floor under a tilted overhang through a narrower lens."""
    floor = ((0, 0, 0), (0, 1, 0))
    return [
        floor_and_wall(0.8),
        planes_frame([floor, ((0.5, 0, 0), (-1, 0, 0))], (-1, 0.6, 2), (0, 0.5, 0)),
        planes_frame([floor, ((0, 0.6, -1), (0, -0.6, 1))], (0, 1, 2.5), (0, 0, 0), fov=45.0),
    ]


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_range_background_and_batch_independence(spec):
    frames = views()
    batch = shade(spec, stack(frames))
    assert batch.shape == (3, 1, 64, 64) and batch.dtype == torch.float32
    for i, frame in enumerate(frames):
        alone = shade(spec, frame)[0]
        assert torch.allclose(batch[i], alone, atol=1e-6)
        assert torch.all((alone >= 0) & (alone <= 1))
        assert torch.all(alone[~frame.mask[0]] == 1.0)
        assert alone[frame.mask[0]].min() < 0.8  # each view is occluded somewhere
    # background buffers are never read: fill them with rough surfaces close to the camera
    sky = ~frames[1].mask
    assert sky.any()
    g = torch.Generator().manual_seed(0)
    xy = common.pixel_centres(64, 64)
    depth = 0.3 + 0.3 * torch.rand(1, 64, 64, generator=g)
    Ns = torch.nn.functional.normalize(torch.randn(1, 3, 64, 64, generator=g) - 2 * Z, dim=1)
    for name, fill in (("Ps", common.unproject(xy, depth, frames[1].K)), ("Ns", Ns)):
        frames[1].buffers[name] = torch.where(sky, fill, frames[1][name])
    assert torch.equal(shade(spec, frames[1]), batch[1:2])


def test_unknown_weighting_is_refused():
    frame = floor_and_wall(1.0, weighting="sky")
    with pytest.raises(ValueError, match="known: cosine, uniform"):
        shade(gtao.SPEC, frame)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_presets_and_ladder_are_valid_settings(spec):
    for setting in [*spec.presets.values(), *spec.ladder]:
        spec.params(**setting)
    assert 6 <= len(spec.ladder) <= 11
    # rising cost: taps (the product of the counts), then the blur radius at equal taps
    blur = spec.params().blur
    cost = [
        (np.prod([v for k, v in s.items() if k != "blur"]), s.get("blur", blur))
        for s in spec.ladder
    ]
    assert cost == sorted(cost) and len(set(cost)) == len(cost)
