"""The dihedral transforms (`augment.py`): every transform is again a valid rendering; the group
closes; mirrored scenes render as flipped images."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dsgen import augment
from dsgen.camera import Camera, look_at, project
from dsgen.effects import RENDERED
from dsgen.sample import decode
from dsgen.scene.model import Material, PointLight, Scene, SceneObject
from dsgen.storage.shards import read_samples
from tests.helpers import box, crate_recipe, tiny, view_context


@pytest.fixture(scope="module")
def recipe(tmp_path_factory):
    return crate_recipe(tmp_path_factory.mktemp("aug"))


@pytest.fixture(scope="module")
def rendered(recipe, tmp_path_factory, mi):
    """One sample per effect (all its buffers), 24x20 so that rotations change the image size."""
    from dsgen.pipeline.run import render_dataset

    out = {}
    root = tmp_path_factory.mktemp("effects")
    for name in RENDERED:
        cfg = tiny(
            recipe,
            name,
            res=24,
            attributes="all",
            params={"moving": "1", "length": "6"} if name == "mb" else {},
        )
        render_dataset(cfg, root / name, show_progress=False)
        ((key, members),) = list(read_samples(root / name / "train" / "aug-000000.tar"))
        out[name] = decode(members)
    return out


def finite_difference_normals(Ps: np.ndarray) -> np.ndarray:
    """Unit normals from central differences of Ps (H, W, 3), oriented towards the camera."""
    dx = Ps[1:-1, 2:] - Ps[1:-1, :-2]
    dy = Ps[2:, 1:-1] - Ps[:-2, 1:-1]
    n = np.cross(dx, dy)
    n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-12
    facing = np.sum(n * Ps[1:-1, 1:-1], -1, keepdims=True) > 0
    return np.where(facing, -n, n)


@pytest.mark.parametrize("name", augment.ALL_EIGHT)
@pytest.mark.parametrize("effect", list(RENDERED))
def test_every_transform_is_a_valid_rendering(rendered, effect, name):
    arrays, reference, meta = rendered[effect]
    ref_name = meta["reference"]
    out, new = augment.transform({**arrays, ref_name: reference}, meta, name)
    K = np.array(new["camera"]["K"])
    m = out["mask"][..., 0] > 0
    assert out["mask"].shape[:2] == (new["camera"]["height"], new["camera"]["width"])
    assert m.sum() == (arrays["mask"] > 0).sum()
    if "Ps" in out:
        rows, cols = np.nonzero(m)
        uv = project(K, out["Ps"][m].astype(np.float64))
        # Half floats hold Ps to ~1e-3 relative: the projection stays inside its pixel.
        assert np.abs(uv - np.stack([cols + 0.5, rows + 0.5], 1)).max() < 0.05
        # Camera to world is still a proper rotation, and world positions are where they were
        # (rotations) or mirrored about the camera's y-z plane (flips).
        R2 = np.array(new["camera"]["to_world"])[:3, :3]
        assert np.isclose(np.linalg.det(R2), 1.0) and np.allclose(R2.T @ R2, np.eye(3))
    if "Ns" in out:
        assert np.all(np.sum(out["Ns"][m] * out["Ps"][m], -1) < 0)
        fd = finite_difference_normals(out["Ps"].astype(np.float64))
        ns = out["Ns"][1:-1, 1:-1]
        # Smooth regions: all neighbours on the same flat facet (equal Ns).
        flat = m[1:-1, 1:-1].copy()
        for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            flat &= (
                np.all(
                    np.abs(np.roll(np.roll(out["Ns"], dy, 0), dx, 1)[1:-1, 1:-1] - ns) < 1e-3, -1
                )
                & np.roll(np.roll(m, dy, 0), dx, 1)[1:-1, 1:-1]
            )
        assert flat.sum() > 20
        assert np.sum(fd[flat] * ns[flat], -1).min() > 0.98
    if "Nw" in out and "Ns" in out:
        np.testing.assert_allclose(out["Ns"][m], out["Nw"][m] @ R2, atol=3e-3)
    if "F" in out:
        np.testing.assert_array_equal(out["F"][..., 1], augment.image(arrays["F"], name)[..., 1])
        assert out["F"][..., 0].min() >= 0 and out["F"][..., 0].max() < np.pi
        moving = out["F"][..., 1] > 0.5
        assert moving.any()
        theta = augment.image(arrays["F"], name)[..., 0][moving]
        v = np.stack([np.cos(theta), np.sin(theta)], -1) @ augment.matrix(name).T
        # Directions are lines, not rays (blur is symmetric): compare modulo pi.
        diff = np.angle(np.exp(2j * (np.arctan2(v[:, 1], v[:, 0]) - out["F"][..., 0][moving])))
        assert np.abs(diff).max() < 2e-2
    assert new["augmentation"]["transform"] == name


def test_group_table_and_round_trips(rendered):
    arrays, reference, meta = rendered["mb"]
    base = augment.transform_arrays({**arrays, "RGB": reference}, "id")

    def apply(arrs, names):
        for n in names:
            arrs = augment.transform_arrays(arrs, n)
        return arrs

    def same(x, y):
        """Byte-identical, but for F's direction: half floats are not closed under theta ->
        pi/2 - theta, so it comes back within a rounding step (mod pi)."""
        exact = all(np.array_equal(x[k], y[k]) for k in x if k != "F")
        turn = np.angle(np.exp(2j * (x["F"][..., 0] - y["F"][..., 0]))) / 2
        return (
            exact and np.array_equal(x["F"][..., 1], y["F"][..., 1]) and np.abs(turn).max() < 2e-3
        )

    assert same(apply(base, ["rot90"] * 4), base)
    for flip in ("flip-h", "flip-v", "transpose", "antitranspose"):
        assert same(apply(base, [flip, flip]), base), flip
    # rot90 then flip-h is flip-v then rot90 (both are the antitranspose), not flip-v then
    # rot270: in the dihedral group a flip conjugates a rotation into its inverse.
    assert augment.compose("rot90", "flip-h") == augment.compose("flip-v", "rot90")
    assert augment.compose("rot90", "flip-h") == "antitranspose"
    assert augment.compose("flip-h", "rot90") == augment.compose("rot270", "flip-h")
    for x in augment.ALL_EIGHT:
        assert augment.compose(x, augment.inverse(x)) == "id"
        for y in augment.ALL_EIGHT:
            lhs = augment.image(augment.image(arrays["Ps"], x), y)
            assert np.array_equal(lhs, augment.image(arrays["Ps"], augment.compose(x, y)))
            twice = augment.camera(augment.camera(meta["camera"], x), y)
            once = augment.camera(meta["camera"], augment.compose(x, y))
            np.testing.assert_allclose(twice["to_world"], once["to_world"], atol=1e-12)


def test_a_mirrored_scene_renders_as_the_flipped_image(mi):
    """Render a scene, and the scene mirrored about the camera's y-z plane: the second is the
    flip-h of the first (attributes exactly, AO within Monte Carlo noise)."""
    from dsgen.effects.ao import AOParams, make_renderer

    objects = [
        box((8, 1, 8), (0, -0.5, 0), "floor"),
        box((0.6, 1.4, 0.6), (0.7, 0.7, -0.3), "post"),
    ]
    ball = trimesh.creation.icosphere(3, 0.5)
    ball.apply_translation([-0.6, 0.5, 0.4])
    objects.append(SceneObject("ball", ball.vertices, ball.faces))
    cam = Camera(look_at([0.4, 1.5, 3.0], [0.1, 0.4, 0.0]), 50.0, 32, 32)
    A = augment.world_mirror("flip-h")
    mirrored = [SceneObject(x.name, x.vertices @ A.T, x.faces[:, ::-1]) for x in objects]
    light = PointLight((1.0, 3.0, 1.0), (30, 30, 30))
    mirrored_light = PointLight(tuple(A @ np.array(light.position)), light.intensity)
    mirror_cam = Camera.from_json(augment.camera(cam.to_json(), "flip-h"))
    mats = [Material((0.6, 0.5, 0.4), (0.2, 0.2, 0.2), 20.0)] * 3
    spp = 1024
    base = view_context(Scene("s", "train", objects), cam, light, mats, spp, seed=1)
    mirror = view_context(Scene("m", "train", mirrored), mirror_cam, mirrored_light, mats, spp, 2)
    ao = make_renderer(AOParams(radius=1.0))
    meta = {"camera": cam.to_json()}
    arrays = {k: v for k, v in base.attributes.items() if k != "object"}
    flipped, _ = augment.transform({**arrays, "AO": ao(base).reference}, meta, "flip-h")
    got = mirror.attributes
    for name in ("Ps", "Ns", "Nw", "Cw", "L", "mask"):
        np.testing.assert_allclose(
            flipped[name], got[name], atol=2e-3 * max(1, np.abs(got[name]).max()), err_msg=name
        )
    diff = flipped["AO"] - ao(mirror).reference
    assert np.abs(diff.mean()) < 0.01 and np.abs(diff).max() < 0.12
