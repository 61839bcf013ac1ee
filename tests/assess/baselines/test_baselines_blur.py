"""The depth-aware denoise that the AO baselines run over their per-pixel-rotated estimates
(common.depth_aware_blur): exact identities, edges it must not cross, and what it buys against
the closed form."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from dsgen.assess.baselines import gtao
from dsgen.assess.baselines.base import Frame
from dsgen.assess.baselines.common import depth_aware_blur
from dsgen.assess.baselines.gtao import normalize
from tests.assess.baselines.test_baselines_ao import (
    SPECS,
    closed_form,
    floor_and_wall,
    floor_pixels,
    shade,
    stack,
    views,
)
from tests.screen import planes_frame

FLOOR = ((0, 0, 0), (0, 1, 0))


pytestmark = pytest.mark.usefixtures("one_thread")


def blur(frame: Frame, ao: torch.Tensor, radius: int, normals: bool = True, **kw) -> torch.Tensor:
    N = normalize(frame["Ns"]) if normals else None
    return depth_aware_blur(ao, frame["Ps"], N, frame.mask, radius, **kw)


def noise(frame: Frame, seed: int = 0) -> torch.Tensor:
    """(B, 1, H, W) uniform noise in [0, 1): a worst-case per-pixel estimate."""
    b, h, w = frame.shape
    return torch.rand(b, 1, h, w, generator=torch.Generator().manual_seed(seed))


def step_frame() -> Frame:
    """A depth discontinuity down the middle: the left half sees the floor y = 0, the right half
    the floor y = -20, about 8 times as far, from the same camera looking down on both."""
    near = planes_frame([FLOOR], (0, 3, 2), (0, 0, 0))
    far = planes_frame([((0, -20, 0), (0, 1, 0))], (0, 3, 2), (0, 0, 0))
    left = torch.arange(64) < 32
    buffers = {n: torch.where(left, near[n], far[n]) for n in near.buffers}
    return Frame(buffers, near.K, near.to_world, {}, [{}])


def holed_frame() -> Frame:
    """A floor filling the view, with a square declared background (mask 0) whose buffers still
    hold the floor: only the mask can keep its pixels out."""
    frame = planes_frame([FLOOR], (0.0, 2.0, 1.0), (0, 0, 0))
    frame.buffers["mask"][..., 20:40, 24:44] = 0
    return frame


def gaussian_blur(image: torch.Tensor, radius: int) -> torch.Tensor:
    """The plain separable Gaussian of the same taps, normalised, valid away from the border."""
    k = torch.arange(-radius, radius + 1, dtype=torch.float32)
    g = torch.exp(-(k**2) / (2 * ((radius + 1) / 2) ** 2))
    g = g / g.sum()
    out = F.conv2d(image, g.view(1, 1, 1, -1))
    return F.conv2d(out, g.view(1, 1, -1, 1))


# --- exact cases ----------------------------------------------------------------------------


@pytest.mark.parametrize("normals", [True, False], ids=["plane", "depth"])
@pytest.mark.parametrize("radius", [1, 2, 4])
def test_a_constant_image_stays_exactly_constant(normals, radius):
    """Over creases, sky and a depth step, any constant on the mask comes back bit for bit, and
    what lies off the mask is neither changed nor spread."""
    frames = [floor_and_wall(0.8), views()[1], step_frame(), holed_frame()]
    assert not frames[1].mask.all() and not frames[3].mask.all()
    for frame in frames:
        for c in (0.0, 0.37, 1.0):
            ao = torch.where(frame.mask, c, 5.0)
            assert torch.equal(blur(frame, ao, radius, normals), ao), c


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
@pytest.mark.parametrize("origin", [(0.0, 1.5, 3.0), (1.0, 0.3, 2.0)])
def test_open_plane_stays_unoccluded_with_the_blur(spec, origin):
    """A single plane, obliquely and at grazing angles: exactly 1 where the raw estimate is
    (hbao, ssao); where float rounding leaves it a few 1e-8 below (gtao), never further."""
    frame = planes_frame([FLOOR], origin, (0, 0, 0), size=64)
    raw = (shade(spec, frame, blur=0) - 1).abs().max()
    assert raw < 3e-7
    for radius in (spec.params().blur, 4):
        assert (shade(spec, frame, blur=radius) - 1).abs().max() <= raw
    if spec.name != "gtao":
        assert torch.all(shade(spec, frame) == 1)


@pytest.mark.parametrize("normals", [True, False], ids=["plane", "depth"])
def test_nothing_crosses_a_depth_discontinuity(normals):
    """Two planes at very different depths, each with its own AO: each side keeps its value,
    and a noisy side blurs exactly as if the other were not there. A blur that ignored depth
    would mix the sides (checked with a huge tolerance)."""
    frame = step_frame()
    left = (torch.arange(64) < 32).expand(1, 1, 64, 64)
    assert frame.mask.all()
    assert torch.all(frame["Ds"][..., 32] > 5 * frame["Ds"][..., 31])  # across the seam
    two = torch.where(left, 0.3, 0.8)
    assert torch.equal(blur(frame, two, 4, normals), two)
    assert not torch.equal(blur(frame, two, 4, normals, depth_tolerance=1e3), two)

    ao = noise(frame)
    both = blur(frame, ao, 4, normals)
    for side in (left, ~left):
        alone = Frame({**frame.buffers, "mask": frame["mask"] * side}, frame.K, frame.to_world)
        assert torch.equal(both[side], blur(alone, ao, 4, normals)[side])
        assert both[side & frame.mask].std() < 0.5 * ao[side & frame.mask].std()


def test_the_faces_of_a_crease_are_kept_apart():
    """Floor and wall meet in a crease, where the wall's tangent plane passes through the floor
    next to it: the normal term keeps each face's AO to itself, and without it they mix."""
    frame = floor_and_wall(0.8)
    floor = frame["Nw"][:, 1:2] > 0.9
    assert floor.any() and (~floor & frame.mask).any()
    two = torch.where(floor, 0.3, 0.8)
    assert torch.equal(blur(frame, two, 3), two)
    assert not torch.equal(blur(frame, two, 3, normal_power=0.0), two)


@pytest.mark.parametrize("radius", [1, 3])
def test_a_tilted_plane_is_blurred_as_a_plain_gaussian(radius):
    """Every tap of a plane lies in the centre's tangent plane, so a plane seen obliquely, with
    depth changing across it, gets the unweighted Gaussian; a plain depth difference would
    instead stop the blur along the slope."""
    frame = planes_frame([FLOOR], (0.0, 2.0, 1.0), (0, 0, 0), size=48)
    assert frame.mask.all()
    ao = noise(frame)
    expected = gaussian_blur(ao, radius)
    crop = (slice(None), slice(None), slice(radius, -radius), slice(radius, -radius))
    torch.testing.assert_close(blur(frame, ao, radius)[crop], expected, atol=1e-5, rtol=0)
    assert (blur(frame, ao, radius, normals=False)[crop] - expected).abs().max() > 1e-2


def test_radius_zero_is_the_identity_and_bad_settings_are_refused():
    frame = floor_and_wall(0.8)
    ao = noise(frame)
    assert blur(frame, ao, 0) is ao
    with pytest.raises(ValueError, match="radius and normal_power must be >= 0"):
        blur(frame, ao, -1)
    with pytest.raises(ValueError, match="depth_tolerance > 0"):
        blur(frame, ao, 2, depth_tolerance=0.0)
    for spec in SPECS:
        with pytest.raises(ValueError, match=f"{spec.name}: blur must be >= 0"):
            spec.params(blur=-1)


# --- what it buys ---------------------------------------------------------------------------


@pytest.mark.parametrize("steps", [8, 16])
def test_the_blur_brings_one_slice_gtao_towards_the_closed_form(steps):
    """One slice per pixel, rotated by noise, is the noisiest GTAO: the default blur more than
    halves its mean error against the floor-by-wall closed form (measured: 0.12 -> 0.043 with 8
    steps, 0.12 -> 0.032 with 16), and a wider blur does not undo that."""
    frame = floor_and_wall(1.0)
    pick, dist = floor_pixels(frame, 1.0)
    expected = closed_form(dist[pick], "cosine")

    def error(radius: int) -> float:
        out = shade(gtao.SPEC, frame, slices=1, steps=steps, blur=radius)[0, 0][pick]
        return float((out - expected).abs().mean())

    raw, default, wide = error(0), error(gtao.GTAOParams.blur), error(4)
    assert gtao.GTAOParams.blur > 0
    assert default < 0.5 * raw and wide < 0.5 * raw, (raw, default, wide)


# --- invariants -----------------------------------------------------------------------------


def test_blur_is_batch_independent():
    frames = views()
    ao = torch.cat([noise(f, i) for i, f in enumerate(frames)])
    batch = stack(frames)
    together = blur(batch, ao, 3)
    for i, frame in enumerate(frames):
        torch.testing.assert_close(
            together[i : i + 1], blur(frame, ao[i : i + 1], 3), atol=1e-6, rtol=0
        )
    assert not torch.equal(together, ao)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_shaders_with_a_wide_blur_are_batch_independent(spec):
    frames = views()
    together = shade(spec, stack(frames), blur=4)
    for i, frame in enumerate(frames):
        torch.testing.assert_close(
            together[i : i + 1], shade(spec, frame, blur=4), atol=1e-6, rtol=0
        )
    assert not math.isclose(float(together.std()), float(shade(spec, stack(frames), blur=0).std()))
