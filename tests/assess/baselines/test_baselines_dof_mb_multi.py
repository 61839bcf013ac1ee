"""Gather depth of field, McGuire motion blur and their multi (AO + DoF) combination: identity
cases, closed-form blurs of planes and of a half-plane silhouette, and depth-aware occlusion."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dsgen.assess.baselines import dof, mb, multi
from dsgen.assess.baselines.base import Frame
from dsgen.camera import Camera, look_at
from tests.screen import planes_frame

S = 64


def buffers_frame(arrays: dict[str, np.ndarray], effect_params: dict | None = None) -> Frame:
    """A one-sample Frame of hand-made (S, S, C) G-buffers seen by a camera looking down -z."""
    cam = Camera(look_at([0, 0, 0], [0, 0, -1]), 60.0, S, S)
    arrays = {k: np.asarray(v, np.float32) for k, v in arrays.items()}
    return Frame.of([(arrays, {"camera": cam.to_json(), "effect_view": {}})], effect_params or {})


def image(out: torch.Tensor) -> np.ndarray:
    """(H, W, C) numpy of the first sample of a (B, C, H, W) result."""
    return out[0].permute(1, 2, 0).numpy()


def full(value: float, c: int = 1) -> np.ndarray:
    return np.full((S, S, c), value)


def halves(left: float, right: float) -> np.ndarray:
    """(S, S, 1): `left` on columns < S/2, `right` on the others."""
    return np.where(np.arange(S)[None, :, None] < S // 2, left, right) * np.ones((S, 1, 1))


def disk_blur(img: np.ndarray, c: float, ss: int = 16) -> np.ndarray:
    """img (H, W, C) convolved with a uniform disk of radius c pixels (each pixel weighted by
    its area inside the disk, supersampled), edges clamped."""
    n = int(math.ceil(c)) + 1
    o = (np.arange(ss) + 0.5) / ss - 0.5
    k = np.zeros((2 * n + 1, 2 * n + 1))
    for i in range(-n, n + 1):
        for j in range(-n, n + 1):
            yy, xx = np.meshgrid(i + o, j + o, indexing="ij")
            k[i + n, j + n] = np.mean(xx**2 + yy**2 <= c * c)
    k /= k.sum()
    p = np.pad(img, ((n, n), (n, n), (0, 0)), mode="edge")
    h, w = img.shape[:2]
    return sum(
        k[i, j] * p[i : i + h, j : j + w] for i in range(2 * n + 1) for j in range(2 * n + 1)
    )


def box_blur_x(img: np.ndarray, length: float, n: int = 401) -> np.ndarray:
    """The mean of img's bilinear interpolant along x over [-length/2, length/2], edges
    clamped: a horizontal box shutter of streak `length` pixels."""
    w = img.shape[1]
    out = np.zeros_like(img)
    for s in np.linspace(-length / 2, length / 2, n):
        xs = np.clip(np.arange(w) + s, 0, w - 1)
        i0 = np.floor(xs).astype(int)
        i1 = np.minimum(i0 + 1, w - 1)
        a = (xs - i0)[None, :, None]
        out += (1 - a) * img[:, i0] + a * img[:, i1]
    return out / n


# ---------------------------------------------------------------------------------------------
# gather-dof


def dof_frame(L, coc, Ds, mask=None) -> Frame:
    return buffers_frame(
        {"L": L, "DfocalB": coc, "Ds": Ds, "mask": full(1.0) if mask is None else mask}
    )


@pytest.mark.parametrize("jitter", [False, True])
def test_dof_without_lens_blur_returns_l_exactly(jitter):
    """B = 0: DfocalB is 0 everywhere, so there is no blur, also across depth edges."""
    rng = np.random.default_rng(1)
    L = rng.random((S, S, 3))
    mask = halves(1.0, 0.0)
    fr = dof_frame(L * mask, full(0.0), halves(2.0, 0.0), mask)
    out = dof.SPEC.shade(fr, dof.GatherDoFParams(jitter=jitter))
    assert torch.equal(out, fr["L"])


@pytest.mark.heavy
@pytest.mark.parametrize("c", [3.0, -5.0, 8.0])
def test_dof_of_a_fronto_parallel_plane_is_a_disk_blur_of_radius_coc(c):
    """A plane at one depth has one CoC c everywhere (sign: either side of the focal plane):
    its image is L convolved with a uniform disk of radius |c|, not |c|/2 or 2|c|; the spiral
    converges to it as taps grow."""
    blocks = np.random.default_rng(2).random((S // 4, S // 4, 3))
    L = blocks.repeat(4, 0).repeat(4, 1)  # detail at the scale of the blur
    fr = dof_frame(L, full(c), full(3.0))
    m = int(abs(c)) + 2  # away from the clamped image edges
    err = {}
    for taps in (16, 128):
        out = image(dof.SPEC.shade(fr, dof.GatherDoFParams(taps=taps)))
        err[taps] = [np.abs(out - disk_blur(L, abs(c) * f))[m:-m, m:-m].mean() for f in (1, 0.5, 2)]
    assert err[128][0] < 0.012
    assert err[128][0] < 0.3 * min(err[128][1:])
    assert err[128][0] < err[16][0]
    assert np.abs(L - disk_blur(L, abs(c)))[m:-m, m:-m].mean() > 0.1  # there was blur to find


def test_dof_preserves_a_constant_image():
    """Constant L through a constant CoC: every normalised gather returns the same value."""
    fr = dof_frame(full(0.37, 3), full(-6.0), full(2.0))
    out = dof.SPEC.shade(fr, dof.GatherDoFParams())
    np.testing.assert_allclose(out.numpy(), 0.37, rtol=1e-5)


@pytest.mark.parametrize("r", [6.0, 10.0])
def test_dof_blurry_foreground_edge_over_sharp_background_is_the_lens_occlusion(r):
    """A near half-plane (CoC r) of light 1 before an in-focus black background: through a thin
    lens a pixel at distance x from the silhouette sees the foreground on the share of its
    CoC disk beyond the edge, a circular segment: seg(x) = (acos(u) - u sqrt(1 - u^2)) / pi,
    u = x / r, outside and 1 - seg(x) inside. The near field bleeds over the sharp background
    and the silhouette turns translucent."""
    fr = dof_frame(halves(1.0, 0.0).repeat(3, -1), halves(-r, 0.0), halves(2.0, 10.0))
    row = image(dof.SPEC.shade(fr, dof.GatherDoFParams(taps=128)))[S // 2, :, 0]
    x = np.arange(S) + 0.5 - S // 2  # signed distance of pixel centres past the edge
    u = np.clip(np.abs(x) / r, 0, 1)
    seg = (np.arccos(u) - u * np.sqrt(1 - u * u)) / np.pi
    expected = np.where(x > 0, seg, 1 - seg)
    np.testing.assert_allclose(row, expected, atol=0.025)
    assert row[S // 2 + int(r) - 2] > 0.01  # bled out to nearly r pixels


def test_dof_blurry_background_does_not_bleed_onto_a_sharp_foreground():
    """An in-focus near half (CoC 0) before a far, blurred, bright background: every lens ray
    of a foreground pixel meets the foreground, which stays exactly L; the background fills in
    behind the edge from its own side (bilinear reads next to the edge aside)."""
    rng = np.random.default_rng(3)
    L = np.where(halves(1.0, 0.0) > 0, 0.2 * rng.random((S, S, 3)), 1.0)
    fr = dof_frame(L, halves(0.0, 8.0), halves(2.0, 10.0))
    out = image(dof.SPEC.shade(fr, dof.GatherDoFParams()))
    np.testing.assert_array_equal(out[:, : S // 2], L[:, : S // 2].astype(np.float32))
    assert out[:, S // 2 :].min() > 0.95


def test_dof_background_receives_only_foreground_blur():
    """Background pixels (mask 0) are black at infinity: far from any surface they stay 0."""
    mask = halves(1.0, 0.0)
    fr = dof_frame(mask.repeat(3, -1), halves(4.0, 0.0), halves(5.0, 0.0), mask)
    out = image(dof.SPEC.shade(fr, dof.GatherDoFParams()))
    assert np.all(out[:, S // 2 + 6 :] == 0)
    assert out[:, S // 2].min() > 0.2  # the blurry surface spills over its silhouette
    assert out[:, S // 2 - 1].max() < 0.9  # and darkens towards it


# ---------------------------------------------------------------------------------------------
# mcguire-mb


def mb_frame(L, angle, length, Ds) -> Frame:
    F = np.concatenate([np.broadcast_to(angle, (S, S, 1)), np.broadcast_to(length, (S, S, 1))], -1)
    return buffers_frame({"L": L, "F": F, "Ds": Ds, "mask": full(1.0)})


def test_mb_half_velocity_follows_the_reference_convention():
    """F = (direction from +x towards +y (image down), streak length): V = length / 2 along it."""
    F = torch.tensor([[0.0, 6.0], [math.pi / 2, 4.0], [math.pi / 4, 2.0]]).T.reshape(1, 2, 3, 1)
    V = mb.half_velocity(F, 16)[0, :, :, 0].T
    s = math.sqrt(0.5)
    np.testing.assert_allclose(V.numpy(), [[3.0, 0.0], [0.0, 2.0], [s, s]], atol=1e-6)


@pytest.mark.parametrize("jitter", [False, True])
def test_mb_without_motion_returns_l_exactly(jitter):
    rng = np.random.default_rng(4)
    fr = mb_frame(rng.random((S, S, 3)), 1.0, 0.0, halves(2.0, 7.0))
    out = mb.SPEC.shade(fr, mb.McGuireMBParams(jitter=jitter))
    assert torch.equal(out, fr["L"])


@pytest.mark.heavy
@pytest.mark.parametrize("length", [5.0, 9.0, 14.0])
def test_mb_of_a_plane_moving_sideways_is_a_box_blur_of_the_streak(length):
    """A plane translating along x at one speed blurs vertical stripes into a box filter of
    the full streak length (half each way), not of half or twice it; it converges in taps."""
    L = np.broadcast_to(((np.arange(S) // 3) % 2)[None, :, None], (S, S, 3)).astype(float)
    fr = mb_frame(L, 0.0, length, full(4.0))
    err = {}
    for taps in (15, 63):
        out = image(mb.SPEC.shade(fr, mb.McGuireMBParams(taps=taps)))
        err[taps] = [np.abs(out - box_blur_x(L, length * f)).mean() for f in (1, 0.5, 2)]
    assert err[63][0] < 0.01
    assert err[15][0] < 0.03
    assert err[63][0] < 0.2 * min(err[63][1:])
    assert err[63][0] < err[15][0]


def test_mb_blurs_across_the_motion_only():
    """Motion at pi/4 (towards +x and +y, image down-right) leaves stripes constant along that
    direction nearly as they are, and blurs stripes constant along the other diagonal."""
    i, j = np.meshgrid(np.arange(S), np.arange(S), indexing="ij")
    along = np.sin(2 * np.pi * (j - i) / 8)[..., None].repeat(3, -1)  # constant along (1, 1)
    across = np.sin(2 * np.pi * (j + i) / 8)[..., None].repeat(3, -1)
    p = mb.McGuireMBParams(taps=31)
    m = slice(10, -10)
    changed = []
    for L in (along, across):
        out = image(mb.SPEC.shade(mb_frame(L, math.pi / 4, 12.0, full(3.0)), p))
        changed.append(np.abs(out - L)[m, m].mean())
    assert changed[0] < 0.1 * changed[1]
    assert changed[1] > 0.4


def test_mb_preserves_a_constant_image():
    fr = mb_frame(full(0.61, 3), 0.7, 11.0, halves(2.0, 6.0))
    out = mb.SPEC.shade(fr, mb.McGuireMBParams())
    np.testing.assert_allclose(out.numpy(), 0.61, rtol=1e-5)


def test_mb_still_foreground_stays_sharp_before_a_moving_background():
    """A static near half before a far half moving fast sideways: the background's streaks
    pass behind the foreground, which keeps its image exactly."""
    rng = np.random.default_rng(5)
    L = np.where(halves(1.0, 0.0) > 0, rng.random((S, S, 3)), 1.0)
    fr = mb_frame(L, 0.0, halves(0.0, 16.0), halves(2.0, 10.0))
    out = image(mb.SPEC.shade(fr, mb.McGuireMBParams(jitter=False)))
    np.testing.assert_allclose(out[:, : S // 2], L[:, : S // 2], atol=1e-6)


def test_mb_moving_foreground_edge_over_a_still_background_is_the_shutter_average():
    """A near half moving sideways at half-velocity v = 6 px over a still black far half: its
    edge sweeps from -v to +v over the box shutter, so a pixel x past the rest edge is covered
    for a share (v - x) / (2 v) of the exposure (clipped to [0, 1]), inside as outside."""
    fr = mb_frame(halves(1.0, 0.0).repeat(3, -1), 0.0, halves(12.0, 0.0), halves(2.0, 10.0))
    row = image(mb.SPEC.shade(fr, mb.McGuireMBParams(taps=31)))[S // 2, :, 0]
    x = np.arange(S) + 0.5 - S // 2  # signed distance of pixel centres past the edge
    np.testing.assert_allclose(row, np.clip((6.0 - x) / 12.0, 0, 1), atol=0.035)
    assert np.all(row[S // 2 + 6 :] == 0)  # half the streak each way, no farther


# ---------------------------------------------------------------------------------------------
# multi-dof-ao


CHEAP_AO = multi.MultiDoFAOParams(slices=2, steps=4)  # AO cost is the test's own, not the lens


def floor_frame(extra: dict, views: list[dict] | None = None, params: dict | None = None):
    """A floor plane seen obliquely (an open plane: AO = 1), with sky above the horizon."""
    fr = planes_frame(
        [((0, 0, 0), (0, 1, 0))], (0, 2, 6), (0, 0, 0), size=S, extra=extra,
        effect_params={"radius": 1.0, "weighting": "cosine", **(params or {})},
    )  # fmt: skip
    if views is not None:
        fr.views = views
    return fr


def test_multi_of_an_open_plane_in_focus_is_l_plus_ambient_albedo():
    """No blur (DfocalB = 0) and nothing occluding (AO = 1): L + ambient * Rdiff, 0 on sky."""
    rng = np.random.default_rng(6)
    L, Rdiff = rng.random((S, S, 3)), rng.random((S, S, 3))
    extra = {"L": L, "Rdiff": Rdiff, "DfocalB": full(0.0)}
    fr = floor_frame(extra, views=[{"ambient": 0.3}])
    out = image(multi.SPEC.shade(fr, CHEAP_AO))
    hit = fr.mask[0, 0].numpy()
    assert 0.2 < hit.mean() < 0.9  # floor and sky both in view
    np.testing.assert_allclose(out[hit], (L + 0.3 * Rdiff)[hit], rtol=1e-4, atol=1e-5)
    assert np.all(out[~hit] == 0)


def test_multi_ambient_falls_back_to_the_data_set_setting():
    rng = np.random.default_rng(7)
    extra = {"L": full(0.0, 3), "Rdiff": rng.random((S, S, 3)), "DfocalB": full(0.0)}
    fr = floor_frame(extra, params={"ambient": [0.2, 0.2]})
    out = image(multi.SPEC.shade(fr, CHEAP_AO))
    hit = fr.mask[0, 0].numpy()
    np.testing.assert_allclose(out[hit], 0.2 * extra["Rdiff"][hit], rtol=1e-4, atol=1e-5)


def test_multi_darkens_a_concave_corner_and_blurs_through_the_lens():
    """Floor meeting a wall: ambient light is occluded near the crease (AO < 1) only; a CoC
    blurs the shaded image without changing its mean much."""
    extra = {"L": full(0.0, 3), "Rdiff": full(1.0, 3), "DfocalB": full(0.0)}
    planes = [((0, 0, 0), (0, 1, 0)), ((0, 0, -2), (0, 0, 1))]
    fr = planes_frame(planes, (0, 1.5, 4), (0, 0.5, -2), size=S, extra=extra)
    fr.views = [{"ambient": 1.0}]
    fr.effect_params.update(radius=1.0, weighting="cosine")
    Ps = fr["Ps"][0].numpy()
    out = multi.SPEC.shade(fr, CHEAP_AO)[0, 0].numpy()
    to_world = fr.to_world[0].numpy()
    world = np.einsum("ij,jhw->ihw", to_world[:3, :3], Ps) + to_world[:3, 3, None, None]
    crease = np.hypot(world[1], world[2] + 2)  # distance to the floor-wall line
    assert out[crease < 0.15].mean() < 0.75
    np.testing.assert_allclose(out[crease > 1.2], 1.0, atol=1e-3)
    fr.buffers["DfocalB"] = torch.full_like(fr["DfocalB"], 4.0)
    blurred = multi.SPEC.shade(fr, CHEAP_AO)[0, 0].numpy()
    assert np.abs(blurred - out).max() > 0.05
    assert abs(blurred.mean() - out.mean()) < 0.02
