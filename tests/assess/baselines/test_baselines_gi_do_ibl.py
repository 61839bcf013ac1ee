"""The gi, do and ibl baselines (ssgi, ssdo, prefiltered-ibl) and their environment map, against
closed forms on analytic planes and constant or linear maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dsgen.assess.baselines import environment, ibl, ssdo, ssgi
from dsgen.assess.baselines.base import Frame
from dsgen.scene import envmaps
from tests.effects.test_ao import ao_closed_form
from tests.screen import planes_frame

pytestmark = pytest.mark.usefixtures("one_thread")


WALL = 1.0
"""The wall's plane is x = WALL; the floor is y = 0."""


def write_map(tmp_path, image: np.ndarray, name: str = "map") -> str:
    path = tmp_path / f"{name}.exr"
    envmaps.write_exr(path, image.astype(np.float32))
    return str(path)


def linear_map(a, height: int = 64) -> np.ndarray:
    """Le(w) = 1 + w.a as a lat-long map (its lobe means are closed form)."""
    d = envmaps.directions(height, 2 * height)
    return np.repeat(1 + d @ np.asarray(a, float), 3).reshape(height, 2 * height, 3)


def floor_wall(size: int = 80, **kw) -> tuple[Frame, torch.Tensor, torch.Tensor]:
    """(frame, floor pixels (H, W) bool, distance to the wall (H, W)) of a floor meeting a wall,
    seen from the open side so that the wall within 2 m of the floor points used is on screen."""
    planes = [((0, 0, 0), (0, 1, 0)), ((WALL, 0, 0), (-1, 0, 0))]
    frame = planes_frame(planes, (-4, 4, 0), (0.6, 0.5, 0), size=size, fov=90, **kw)
    R, o = frame.to_world[0, :3, :3], frame.to_world[0, :3, 3]
    world = torch.einsum("ij,jhw->ihw", R, frame["Ps"][0]) + o[:, None, None]
    floor = (frame["Nw"][0, 1] > 0.5) & frame.mask[0, 0] & (world[2].abs() < 2.0)
    return frame, floor, WALL - world[0]


def binned(est: torch.Tensor, expected: np.ndarray, d: np.ndarray, edges) -> list:
    """[(bin, mean estimate, mean expectation)] over distance bins."""
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        s = (d >= lo) & (d < hi)
        assert s.sum() >= 15, (lo, hi, s.sum())
        out.append(((lo, hi), float(est[s].mean()), float(expected[s].mean())))
    return out


# ---- environment map


def test_lookup_convention_rows_and_longitude():
    """+Y reads row 0, -Y the last row; a horizontal direction at longitude phi reads the column
    at u = atan2(x, -z) / 2 pi, and u wraps between the last column and the first."""
    h, w = 8, 16
    rows = torch.arange(h, dtype=torch.float32)[:, None].expand(h, w)
    cols = torch.arange(w, dtype=torch.float32)[None].expand(h, w)
    image = torch.stack([rows, cols, rows * 0])
    d = torch.tensor([[0.0, 1, 0], [0, -1, 0]]).T[None]
    out = environment.lookup(image, d)[0]
    assert out[0].tolist() == [0.0, h - 1]
    for j in (0, 3, 9, 15):
        phi = 2 * math.pi * (j + 0.5) / w
        d = torch.tensor([[math.sin(phi), 0.0, -math.cos(phi)]]).T[None]
        assert environment.lookup(image, d)[0, 1, 0].item() == pytest.approx(j, abs=1e-4)
    minus_z = environment.lookup(image, torch.tensor([[0.0, 0, -1]]).T[None])[0, 1, 0]
    assert minus_z.item() == pytest.approx((w - 1) / 2, abs=1e-4)  # halfway across the seam
    plus_x = environment.lookup(image, torch.tensor([[1.0, 0, 0]]).T[None])[0, 1, 0]
    assert plus_x.item() == pytest.approx(w / 4 - 0.5, abs=1e-4)  # u = 1/4


def test_lookup_matches_the_renderer(mi):
    from dsgen.render.environment import Environment, load

    image = load(envmaps.resolve("studio"))
    rng = np.random.default_rng(1)
    d = rng.normal(size=(4000, 3)).astype(np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    c = Environment(image).eval(mi.Vector3f(*(mi.Float(d[:, i]) for i in range(3))))
    ref = np.stack([np.array(c.x), np.array(c.y), np.array(c.z)], -1)
    ours = environment.load("studio").eval(torch.from_numpy(d).T[None])[0].T.numpy()
    assert np.abs(ours - ref).max() < 1e-4 * np.abs(ref).max()


def test_hdr_maps_are_refused_with_a_reason(tmp_path):
    path = tmp_path / "a.hdr"
    path.write_bytes(b"#?RADIANCE\n")
    with pytest.raises(ValueError, match="only .exr"):
        environment.read_map(path)


@pytest.mark.parametrize("n", [1.0, 8.0, 60.0])
def test_phong_filter_of_a_linear_map_is_closed_form(n):
    """For Le = 1 + w.a the lobe (n+1)/2pi max(0, w.r)^n has mean 1 + (a.r) (n+1)/(n+2)."""
    a = np.array([0.3, 0.5, -0.4])
    image = torch.from_numpy(linear_map(a, 128)).permute(2, 0, 1).float().contiguous()
    h = environment.lobe_height(n, 64)
    out = environment.phong_filter(image, n, h)[0]  # (h, 2h)
    r = torch.from_numpy(envmaps.directions(h, 2 * h)).float()
    expected = 1 + (r @ torch.tensor(a, dtype=torch.float32)) * (n + 1) / (n + 2)
    assert (out - expected).abs().max() < 0.01


# ---- prefiltered-ibl


def surface_frame(nw, cw, rdiff, rspec, rgloss, envmap: str) -> Frame:
    """A (1, C, 1, P) frame of P surface points with the ibl inputs."""
    p = len(nw)

    def col(x, c):
        return np.asarray(x, np.float32).reshape(1, p, c)

    arrays = {
        "Nw": col(nw, 3),
        "Cw": col(cw, 3),
        "Rdiff": col(rdiff, 3),
        "Rspec": col(rspec, 3),
        "Rgloss": col(rgloss, 1),
        "mask": np.ones((1, p, 1), np.float32),
    }
    meta = {"camera": {"K": np.eye(3).tolist(), "to_world": np.eye(4).tolist()}}
    return Frame.of([(arrays, meta)], {"envmap": envmap})


def random_units(n: int, seed: int) -> np.ndarray:
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


FAST_IBL = ibl.PrefilteredIBLParams(resolution=48)


def test_ibl_constant_map_at_normal_incidence(tmp_path):
    """Seen along the normal, the normalised Phong lobe integrates cos to exactly
    (n + 2)/(2 pi) * 2 pi/(n + 2) = 1, so a constant map c gives Rdiff c + Rspec c."""
    c = np.array([0.7, 1.3, 2.0])
    path = write_map(tmp_path, np.ones((32, 64, 3)) * c)
    n = random_units(40, 0)
    rd = np.random.default_rng(1).uniform(0, 0.6, (40, 3))
    rs = np.random.default_rng(2).uniform(0, 0.4, (40, 3))
    gloss = np.geomspace(1, 300, 40)
    out = ibl.shade(surface_frame(n, n, rd, rs, gloss, path), FAST_IBL)[0, :, 0].T.numpy()
    np.testing.assert_allclose(out, (rd + rs) * c, rtol=2e-3)


def test_ibl_constant_map_oblique_against_numeric_integral(tmp_path):
    """Off normal incidence the lobe is clipped by the horizon; for a constant map the
    approximation is exact, so it must match a brute-force integral of Le f cos."""
    path = write_map(tmp_path, np.ones((32, 64, 3)))
    d = envmaps.directions(512, 1024).reshape(-1, 3)
    omega = np.repeat(
        (np.cos(np.arange(512) * np.pi / 512) - np.cos(np.arange(1, 513) * np.pi / 512))
        * (2 * np.pi / 1024),
        1024,
    )
    N = np.array([0.0, 1.0, 0.0])
    for n in (1.0, 5.0, 40.0):
        for angle in (30, 60, 80):
            t = np.radians(angle)
            C = np.array([np.sin(t), np.cos(t), 0.0])
            R = 2 * np.cos(t) * N - C
            lobe = (n + 2) / (2 * np.pi) * np.clip(d @ R, 0, None) ** n
            exact = (lobe * np.clip(d @ N, 0, None) * omega).sum()
            frame = surface_frame([N], [C], [[0, 0, 0]], [[1, 1, 1]], [n], path)
            got = ibl.shade(frame, FAST_IBL)[0, 0, 0, 0].item()
            assert got == pytest.approx(exact, rel=5e-3), (n, angle)


def test_ibl_pure_diffuse_constant_map_is_exactly_rdiff_c(tmp_path):
    path = write_map(tmp_path, np.full((32, 64, 3), 1.7))
    n, v = random_units(30, 3), random_units(30, 4)
    v = np.where((n * v).sum(1, keepdims=True) < 0, -v, v)
    rd = np.random.default_rng(5).uniform(0, 1, (30, 3))
    out = ibl.shade(surface_frame(n, v, rd, rd * 0, np.full(30, 20.0), path), FAST_IBL)
    np.testing.assert_allclose(out[0, :, 0].T.numpy(), rd * 1.7, rtol=1e-5)


def test_ibl_diffuse_of_a_linear_map_is_closed_form(tmp_path):
    """Le = 1 + w.a: the irradiance over pi at normal N is 1 + (2/3) a.N."""
    a = np.array([0.2, 0.6, 0.1])
    path = write_map(tmp_path, linear_map(a, 64))
    n = random_units(50, 6)
    out = ibl.shade(
        surface_frame(n, n, np.ones((50, 3)), np.zeros((50, 3)), np.ones(50), path), FAST_IBL
    )[0, 0, 0].numpy()
    np.testing.assert_allclose(out, 1 + 2 / 3 * n @ a, atol=5e-3)


def test_ibl_is_batch_independent_and_black_on_background():
    frames = [
        planes_frame(
            [((0, 0, 0), (0, 1, 0))],
            origin,
            (0, 0.8, -2),
            size=24,
            extra={
                "Rdiff": np.full((24, 24, 3), 0.4),
                "Rspec": np.full((24, 24, 3), 0.3),
                "Rgloss": np.full((24, 24, 1), g),
            },
            effect_params={"envmap": "studio"},
        )
        for origin, g in (((0, 1, 2), 5.0), ((1, 2, 1), 80.0), ((-1, 0.5, 3), 300.0))
    ]
    alone = torch.cat([ibl.shade(f, FAST_IBL) for f in frames])
    batch = Frame(
        {k: torch.cat([f.buffers[k] for f in frames]) for k in frames[0].buffers},
        torch.cat([f.K for f in frames]),
        torch.cat([f.to_world for f in frames]),
        {"envmap": "studio"},
    )
    together = ibl.shade(batch, FAST_IBL)
    torch.testing.assert_close(together, alone)
    hit = batch.mask.expand_as(alone)
    assert (alone[~hit] == 0).all() and (~hit).any()
    assert alone[hit].min() > 0


# ---- ssdo


def test_ssdo_constant_map_open_plane_is_c(tmp_path):
    """Nothing blocks on an open plane and (1/pi) int c cos dw = c; the tangent-plane depth
    test must never let the plane hide its own samples."""
    c = np.array([0.4, 0.9, 1.6])
    path = write_map(tmp_path, np.ones((32, 64, 3)) * c)
    frame = planes_frame(
        [((0, 0, 0), (0, 1, 0))],
        (0, 2, 3),
        (0, 0.8, 0),
        size=48,
        effect_params={"envmap": path, "radius": 1.0},
    )
    out = ssdo.shade(frame, ssdo.SSDOParams(samples=24, steps=3, resolution=32))
    m = frame.mask[0, 0]
    torch.testing.assert_close(
        out[0][:, m].T, torch.tensor(c).float().expand(int(m.sum()), 3), rtol=1e-5, atol=1e-5
    )
    assert (out[0][:, ~m] == 0).all() and (~m).any()


def marched_visibility(d: np.ndarray, radius: float, steps: int) -> np.ndarray:
    """Expected visibility under `steps` points per cosine direction, stratified in [0, radius)
    with one jitter: the wall at t = d / w_x is found unless all points fall short of it,
    which happens with probability max(0, 1 - steps (1 - t / radius)). Integrated numerically
    over the unit disk (Malley: directions w = (x, sqrt(1 - r^2), z))."""
    g = (np.arange(400) + 0.5) / 400 * 2 - 1
    x, z = np.meshgrid(g, g)
    disk = x * x + z * z < 1
    wx = x[disk & (x > 0)]
    values, index = np.unique(np.round(d, 4), return_inverse=True)
    t = values[:, None] / wx[None]
    found = np.clip(steps * (1 - t / radius), 0, 1).sum(1) / disk.sum()
    return (1 - found)[index]


@pytest.mark.heavy
@pytest.mark.parametrize("steps", [1, 8])
def test_ssdo_near_a_wall_darkens_as_its_sampling_predicts(tmp_path, steps):
    """Constant map c: DO is c times the visible share of cosine directions. RGS09's single
    point per direction finds a wall at distance t with probability 1 - t / r (less darkening
    than AO); stratified steps find it almost surely, converging to the AO closed form."""
    path = write_map(tmp_path, np.full((32, 64, 3), 2.0))
    frame, floor, d = floor_wall(effect_params={"envmap": path, "radius": 1.0})
    p = ssdo.SSDOParams(samples=96 // steps, steps=steps, resolution=32, blur=0)  # raw
    out = ssdo.shade(frame, p)[0, 0] / 2.0
    dist = d[floor].numpy()
    sel = dist < 1.05
    expected = marched_visibility(dist[sel], 1.0, steps)
    ao = np.array([ao_closed_form(x, 1.0, "cosine") for x in dist[sel]])
    assert (expected >= ao - 1e-9).all()
    if steps > 1:
        assert np.abs(expected - ao).max() < 0.03
    # 96 points x >= 15 pixels per bin: noise ~0.005; the wall is resolved to one pixel
    # (~0.1 m), so bins start 1.5 pixels from the corner
    for (lo, hi), got, want in binned(out[floor][sel], expected, dist[sel], [0.15, 0.4, 0.7, 1.0]):
        assert got == pytest.approx(want, abs=0.015), (lo, hi, got, want)
    assert (out[floor & (d > 1.1)] == 1.0).all()  # out of the radius: exactly unoccluded


def test_ssdo_radius_and_batch_independence():
    frames = [
        floor_wall(size=40, effect_params={"envmap": "sky", "radius": r})[0] for r in (1.0, 1.0)
    ]
    frames[1] = planes_frame(
        [((0, 0, 0), (0, 1, 0))],
        (0, 2, 3),
        (0, 0, 0),
        size=40,
        effect_params={"envmap": "sky", "radius": 1.0},
    )
    p = ssdo.SSDOParams(samples=8, resolution=32)
    alone = torch.cat([ssdo.shade(f, p) for f in frames])
    batch = Frame(
        {k: torch.cat([f.buffers[k] for f in frames]) for k in ("Ps", "Ns", "mask")},
        torch.cat([f.K for f in frames]),
        torch.cat([f.to_world for f in frames]),
        {"envmap": "sky", "radius": 1.0},
    )
    torch.testing.assert_close(ssdo.shade(batch, p), alone)
    tiny = floor_wall(size=40, effect_params={"envmap": "sky", "radius": 0.02})
    open_sky = ssdo.shade(tiny[0], p)
    near = ssdo.shade(frames[0], p)
    floor = tiny[1] & (tiny[2] < 0.5)
    assert (near[0][:, floor].mean() < 0.9 * open_sky[0][:, floor].mean()).item()


# ---- ssgi


def test_ssgi_is_zero_without_direct_light():
    frame, _, _ = floor_wall(size=48, extra={"Ldiff": np.zeros((48, 48, 3))})
    out = ssgi.shade(frame, ssgi.SSGIParams(directions=8, steps=4))
    assert (out == 0).all()


def test_ssgi_open_plane_gets_no_bounce():
    """No point of a plane faces another: whatever its light, no bounce."""
    lit = np.random.default_rng(0).uniform(0, 1, (48, 48, 3))
    frame = planes_frame(
        [((0, 0, 0), (0, 1, 0))], (0, 2, 3), (0, 0, 0), size=48, extra={"Ldiff": lit}
    )
    assert (ssgi.shade(frame, ssgi.SSGIParams(directions=8, steps=4)) == 0).all()


@pytest.mark.heavy
@pytest.mark.parametrize(
    ("directions", "steps", "edges"),
    [(32, 12, [0.3, 0.6, 1.0, 1.5, 2.5]), (96, 2, [0.3, 0.6, 1.0])],
)
def test_ssgi_floor_by_a_lit_wall_matches_the_form_factor(directions, steps, edges):
    """A wall of constant Ldiff c beside a dark floor: the reference at a floor point d from the
    wall is c times the cosine-weighted share of directions that meet the wall within the
    radius, 1 - AO(d, radius). With 2 steps a wall 1 - 1.75 m away is found only sometimes and
    the weight must undo that (without it the 0.6-1 m bin is a third low). Noise: >= 15
    pixels per bin (< 0.005); the wall is resolved to ~0.1 m (one pixel), so bins start 3
    pixels from the corner; tolerance 0.015 on values 0.01-0.3."""
    R = 2.0
    frame, floor, d = floor_wall(effect_params={"radius": R})
    wall = frame["Nw"][:, 0] < -0.5
    frame.buffers["Ldiff"] = wall[:, None].float().expand(-1, 3, -1, -1) * 0.8
    out = ssgi.shade(frame, ssgi.SSGIParams(directions=directions, steps=steps, blur=0))
    dist = d[floor].numpy()
    expected = 0.8 * (1 - np.array([ao_closed_form(x, R, "cosine") for x in dist]))
    for (lo, hi), got, want in binned(out[0, 1][floor], expected, dist, edges):
        assert got == pytest.approx(want, abs=0.015), (lo, hi, got, want)
    torch.testing.assert_close(out[:, 0], out[:, 2])  # grey light stays grey
    assert (out[0][:, (d > R + 0.05) & floor] == 0).all()  # the wall is out of reach


def test_ssgi_is_linear_in_light_and_batch_independent():
    frame, floor, _ = floor_wall(size=40, effect_params={"radius": 2.0})
    rng = np.random.default_rng(7)
    light = torch.from_numpy(rng.uniform(0, 1, (1, 3, 40, 40)).astype(np.float32))
    frame.buffers["Ldiff"] = light
    p = ssgi.SSGIParams(directions=6, steps=4)
    one = ssgi.shade(frame, p)
    assert one[0][:, floor].mean() > 0.01
    twice = Frame(
        {**frame.buffers, "Ldiff": 2 * light}, frame.K, frame.to_world, frame.effect_params
    )
    torch.testing.assert_close(ssgi.shade(twice, p), 2 * one)
    pair = Frame(
        {
            k: torch.cat([v, (twice if k == "Ldiff" else frame).buffers[k]])
            for k, v in frame.buffers.items()
        },
        frame.K.repeat(2, 1, 1),
        frame.to_world.repeat(2, 1, 1),
        frame.effect_params,
    )
    torch.testing.assert_close(ssgi.shade(pair, p), torch.cat([one, 2 * one]))


# ---- the blur over ssdo's and ssgi's per-pixel-rotated estimates


def test_the_blur_brings_the_cheapest_ssdo_and_ssgi_towards_their_expectation(tmp_path):
    """One direction (ssdo) or 2 x 2 points (ssgi) per pixel, rotated by noise, are the cheapest
    same-time rungs: the default blur halves their mean error on a floor beside a wall, against
    what the estimators converge to (measured: ssdo 0.121 -> 0.054, ssgi 0.206 -> 0.050)."""
    path = write_map(tmp_path, np.full((32, 64, 3), 2.0))
    frame, floor, d = floor_wall(effect_params={"envmap": path, "radius": 1.0})
    sel = floor & (d > 0.15) & (d < 1.05)
    expected = torch.from_numpy(2.0 * marched_visibility(d[sel].numpy(), 1.0, 1)).float()

    def do_error(blur: int) -> float:
        out = ssdo.shade(frame, ssdo.SSDOParams(samples=1, resolution=32, blur=blur))
        return float((out[0, 0][sel] - expected).abs().mean())

    assert ssdo.SSDOParams.blur > 0
    assert do_error(ssdo.SSDOParams.blur) < 0.5 * do_error(0)

    R = 2.0
    frame, floor, d = floor_wall(effect_params={"radius": R})
    wall = frame["Nw"][:, 0] < -0.5
    frame.buffers["Ldiff"] = wall[:, None].float().expand(-1, 3, -1, -1) * 0.8
    sel = floor & (d > 0.3) & (d < 1.5)
    bounce = [0.8 * (1 - ao_closed_form(x, R, "cosine")) for x in d[sel].numpy()]

    def gi_error(blur: int) -> float:
        out = ssgi.shade(frame, ssgi.SSGIParams(directions=2, steps=2, blur=blur))
        return float((out[0, 1][sel] - torch.tensor(bounce)).abs().mean())

    assert ssgi.SSGIParams.blur > 0
    assert gi_error(ssgi.SSGIParams.blur) < 0.5 * gi_error(0)


@pytest.mark.parametrize("spec", [ssdo.SPEC, ssgi.SPEC], ids=lambda s: s.name)
def test_ssdo_and_ssgi_refuse_a_negative_blur(spec):
    with pytest.raises(ValueError, match=f"{spec.name}: blur must be >= 0"):
        spec.params(blur=-1)
