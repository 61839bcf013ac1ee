"""Separable SSS and FXAA: the SSS kernel against the Christensen-Burley profile's closed forms and
the reference's own sum on analytic planes, FXAA's identities and its gain on a rendered edge."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.integrate import quad

from dsgen.assess.baselines import fxaa, sss
from dsgen.assess.baselines.base import Frame
from dsgen.camera import Camera, look_at
from dsgen.effects import burley
from tests.helpers import view_context
from tests.screen import planes_frame

ALBEDO = sss.SeparableSSSParams().albedo
S_ALBEDO = float(burley.scale(ALBEDO))
FACING = ((0, 0, 0), (0, 0, -1))  # camera at the origin looking down -z (world)


pytestmark = pytest.mark.usefixtures("one_thread")


def plane(z: float, L, d: float, size: int = 64, tilt_deg: float = 0.0, **effect_params) -> Frame:
    """The plane through (0, 0, -z) tilted about x by tilt_deg, lit by L (H, W, 3) or a constant,
    with mean free path Rscatt = d s(ALBEDO), so that the baseline's d is `d`."""
    t = np.radians(tilt_deg)
    extra = {
        "L": np.broadcast_to(np.asarray(L, float), (size, size, 3)),
        "Rscatt": np.full((size, size, 3), d * S_ALBEDO),
    }
    params = {"max_radius": 16, "energy": 0.99, **effect_params}
    planes = [((0, 0, -z), (0, np.sin(t), np.cos(t)))]
    return planes_frame(planes, *FACING, size=size, fov=60.0, extra=extra, effect_params=params)


def image(frame: Frame, **params) -> np.ndarray:
    """(H, W, 3) separable SSS of the frame's first view."""
    with torch.no_grad():
        out = sss.SPEC.shade(frame, sss.SeparableSSSParams(**params))
    return out[0].permute(1, 2, 0).numpy()


# ---------------- separable SSS: the kernel ----------------


def test_projected_profile_is_the_burley_profile_integrated_along_a_line():
    for x in (0.05, 0.5, 2.0, 7.0):
        line, _ = quad(lambda y, x=x: burley.profile(np.hypot(x, y), 1.0), -np.inf, np.inf)
        got = float(sss.projected_profile(torch.tensor(x, dtype=torch.float64)))
        assert got == pytest.approx(line, rel=1e-6), x
    # Its mass over the line is the 2-D profile's, 1: half on each side.
    assert float(sss.projected_cdf(torch.tensor([60.0], dtype=torch.float64))) == pytest.approx(
        0.5, abs=1e-6
    )


@pytest.mark.parametrize("taps", [5, 17, 41])
def test_kernel_holds_unit_weight_and_the_profiles_second_moment(taps):
    offsets, weights = (np.array(v) for v in sss.kernel(taps, 2.0, 0.99))
    assert weights.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(offsets, -offsets[::-1]) and np.allclose(weights, weights[::-1])
    # Per axis the Burley profile has variance 7 d^2 (int R r^2 dA = 14 d^2); the kernel cuts
    # it at the radius holding 99 % of the energy, which keeps about 88 % of it.
    reach = float(burley.radius_for_energy(0.99, 1.0))
    cut, _ = quad(lambda u: float(sss.projected_profile(torch.tensor(u))) * u * u, 0, reach)
    cut_mass = 2 * float(sss.projected_cdf(torch.tensor([reach], dtype=torch.float64)))
    assert 2 * cut / cut_mass == pytest.approx((weights * offsets**2).sum(), rel=0.03 + 0.5 / taps)
    assert 6.0 < 2 * cut / cut_mass < 7.0


# ---------------- separable SSS: identities on planes ----------------


def test_no_scattering_returns_the_input():
    rng = np.random.default_rng(0)
    L = rng.uniform(0, 4, (48, 48, 3))
    for d in (0.0, 1e-9):
        frame = plane(2.0, L, d, size=48)
        for footprint in (True, False):
            np.testing.assert_allclose(image(frame, footprint=footprint), L, rtol=0, atol=1e-6)


def test_uniform_light_on_a_fronto_parallel_plane_keeps_its_energy():
    frame = plane(2.0, 1.0, 0.02)  # d = 0.55 px, 99 % of R within 7.1 px
    inner = (slice(8, -8), slice(8, -8))
    np.testing.assert_allclose(image(frame, footprint=False)[inner], 1.0, atol=1e-5)
    # Near the image border the light from beyond it is lost (as in the reference).
    assert image(frame, footprint=False)[32, 0].max() < 0.97


@pytest.mark.parametrize("tilt", [0.0, 45.0, 65.0])
def test_footprint_energy_matches_the_reference_sum_on_tilted_planes(tilt):
    """The reference sums R over pixels weighted by their area with a disk self term: on a
    fronto-parallel plane it keeps 94-98 % of L, on oblique planes it gains; the baseline
    predicts it from the pixel footprint, Jimenez's plain blur keeps 1."""
    d = 0.02
    frame = plane(2.0, 1.0, d, tilt_deg=tilt)
    a = {k: v[0].permute(1, 2, 0).numpy() for k, v in frame.buffers.items()}
    mask = a["mask"][..., 0] > 0.5
    ref = burley.scatter(
        a["Ps"], a["Ns"], a["L"], np.full_like(a["L"], ALBEDO), a["Rscatt"], mask * 0, mask,
        float(frame.K[0, 0, 0]), 16, 0.99,
    )  # fmt: skip
    inner = (slice(24, 40), slice(24, 40))
    ours = image(frame)[inner]
    assert np.abs(ours / ref[inner] - 1).max() < 0.03
    plain = image(frame, footprint=False)[inner]
    np.testing.assert_allclose(plain, 1.0, atol=1e-5)
    assert np.abs(ref[inner] - 1).mean() > 0.02  # so the footprint term is needed


@pytest.mark.heavy
def test_a_lit_half_plane_spreads_like_the_projected_profile():
    """A step in L on a fronto-parallel plane blurs into the profile's 1-D CDF, width ~ d."""
    size, z = 128, 2.0
    L = np.zeros((size, size, 3))
    L[:, size // 2 :] = 1.0
    f = 0.5 * size / np.tan(np.radians(30.0))
    x = np.arange(size) + 0.5 - size // 2  # pixels from the step
    widths = []
    for d in (0.02, 0.04, 0.08):  # 1.1, 2.2, 4.4 px
        frame = plane(z, L, d, size=size, max_radius=64)
        row = image(frame, footprint=False, taps=41)[size // 2, :, 0]
        u = torch.tensor(np.abs(x) * z / f / d, dtype=torch.float64)
        expected = 0.5 + np.sign(x) * sss.projected_cdf(u).numpy()
        centre = slice(size // 2 - 24, size // 2 + 24)
        assert np.abs(row[centre] - expected[centre]).max() < 0.03, d
        widths.append(
            np.interp(0.75, row[centre], x[centre]) - np.interp(0.25, row[centre], x[centre])
        )
    assert widths[1] / widths[0] == pytest.approx(2, rel=0.15)
    assert widths[2] / widths[1] == pytest.approx(2, rel=0.15)


def stitched(near: Frame, far: Frame, cut: int) -> Frame:
    """The near frame's columns < cut beside the far frame's: a depth discontinuity."""
    keep = torch.arange(near.shape[-1]) < cut
    buffers = {k: torch.where(keep, near[k], far[k]) for k in near.buffers}
    return Frame(buffers, near.K, near.to_world, near.effect_params, near.views)


def test_no_light_crosses_a_depth_discontinuity():
    d = 0.02  # 1.1 px on the near plane, 99 % of R within 14 px
    frame = stitched(plane(2.0, 1.0, d), plane(20.0, 0.0, d), 32)
    out = image(frame, footprint=False)
    np.testing.assert_allclose(out[16:48, 16:32], 1.0, atol=1e-5)  # nothing lost to the far one
    assert np.all(out[:, 32:] == 0)  # nothing gained from the near one
    bleed = image(frame, footprint=False, follow_surface=0.0)
    # Without the depth test the near plane's light leaks out (the far plane's kernel is ten
    # times narrower on screen, so it gains only next to the step).
    assert bleed[16:48, 30].max() < 0.97 and bleed[16:48, 32].min() > 1e-3


# ---------------- FXAA ----------------


def fxaa_image(L: np.ndarray, **params) -> torch.Tensor:
    """(1, 3, H, W) FXAA of the image L (H, W, 3)."""
    buffers = {
        "L": torch.from_numpy(L.transpose(2, 0, 1)[None].copy()).float(),
        "mask": torch.ones(1, 1, *L.shape[:2]),
    }
    frame = Frame(buffers, torch.eye(3)[None], torch.eye(4)[None])
    with torch.no_grad():
        return fxaa.SPEC.shade(frame, fxaa.FXAAParams(**params))


def test_fxaa_leaves_a_flat_image_unchanged():
    L = np.full((32, 40, 3), (0.3, 1.7, 0.05))
    for preset in fxaa.PRESETS:
        assert torch.equal(
            fxaa_image(L, preset=preset)[0], torch.from_numpy(L).permute(2, 0, 1).float()
        )


def test_fxaa_leaves_contrast_below_its_thresholds_alone():
    rng = np.random.default_rng(1)
    L = 0.5 + 0.02 * rng.uniform(-1, 1, (32, 32, 3))  # luma contrast < 0.166 of the max luma
    expected = torch.from_numpy(L).permute(2, 0, 1).float()
    assert torch.equal(fxaa_image(L)[0], expected)
    # Dark detail under edge_threshold_min is also left alone, brighter copies are not.
    dark = 0.002 * rng.uniform(0, 1, (32, 32, 3))
    assert torch.equal(fxaa_image(dark)[0], torch.from_numpy(dark).permute(2, 0, 1).float())
    assert not torch.equal(
        fxaa_image(dark * 100)[0], torch.from_numpy(dark * 100).permute(2, 0, 1).float()
    )


@pytest.fixture(scope="module")
def rendered_edges(mi):
    """A 48 x 48 aa sample: two lit plates at different depths with slanted edges over the
    background; the aliased L and the 8 x 8 supersampled reference."""
    from dsgen.effects.aa import AAParams, make_renderer
    from dsgen.scene.model import Material, PointLight, Scene, SceneObject

    objects = []
    for name, angle, shift, z in (("a", 17.0, -0.4, 4.0), ("b", -31.0, 0.5, 5.0)):
        m = trimesh.creation.box((2.0, 2.0, 0.01))
        m.apply_transform(trimesh.transformations.rotation_matrix(np.radians(angle), [0, 0, 1]))
        m.apply_translation([shift, 0.3 * shift, -z])
        objects.append(SceneObject(name, m.vertices, m.faces))
    scene = Scene("plates", "train", objects)
    cam = Camera(look_at([0, 0, 0], [0, 0, -1]), 40.0, 48, 48)
    light = PointLight((0.5, 1.0, 2.0), (40.0, 40.0, 40.0))
    mats = [
        Material((0.8, 0.5, 0.3), (0.0, 0.0, 0.0), 1.0),
        Material((0.2, 0.6, 0.9), (0.1,) * 3, 20.0),
    ]
    ctx = view_context(scene, cam, light, mats, spp=1)
    ref = make_renderer(AAParams(factor=8))(ctx).reference
    return ctx.attributes["L"], ref


def test_fxaa_brings_aliased_edges_closer_to_the_supersampled_reference(rendered_edges):
    L, ref = rendered_edges
    out = fxaa_image(L)[0].permute(1, 2, 0).numpy()
    edge = np.abs(ref - L).max(-1) > 0.05 * ref.max()
    assert edge.sum() > 40
    rmse = lambda x: float(np.sqrt(((x - ref)[edge] ** 2).mean()))  # noqa: E731
    assert rmse(out) < 0.7 * rmse(L), (rmse(out), rmse(L))
    flat = ~edge
    assert np.abs(out - L)[flat].mean() < 0.1 * np.abs(out - L)[edge].mean()
