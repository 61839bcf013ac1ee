"""Real Shading from RGB-D captures: a rendered data set exported as a TUM capture and ingested
gives back its Ps, Ds, Ns and mask; a real Middlebury stereo pair (scikit-image's motorcycle,
ground-truth disparity) ingests into healthy normals; an rs network trains, resumes, evaluates;
rs data refuses rotations and flips, and rendering rs points to ingest."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from dsgen.cli import app
from dsgen.datasets.checks import verify
from dsgen.sample import decode
from dsgen.storage.shards import read_samples


def cli(*args) -> object:
    return CliRunner().invoke(app, [str(a) for a in args])


def samples(ds: Path) -> dict[str, tuple]:
    out = {}
    for shard in sorted(ds.glob("*/*.tar")):
        for key, members in read_samples(shard):
            out[key] = decode(members)
    return out


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, mi):
    """Three views of courtyard with every buffer, exported as a capture and ingested."""
    root = tmp_path_factory.mktemp("rgbd")
    ok = cli("render", "--effect", "ao", "--scenes", "courtyard", "--views", "3", "--val-fraction",
             "0", "--test-views", "0", "--res", "48", "--spp", "2", "--attributes", "all",
             "--out", root / "ds")  # fmt: skip
    assert ok.exit_code == 0, ok.output
    assert cli("export-rgbd", root / "ds", "--out", root / "cap").exit_code == 0
    done = cli("ingest", "rgbd", root / "cap", "--out", root / "rs", "--split-by", "frame",
               "--val-fraction", "0", "--max-depth", "60")  # fmt: skip
    assert done.exit_code == 0, done.output
    return root


def near_edges(a: dict) -> np.ndarray:
    """Pixels within one pixel of a depth discontinuity (a 5 % step) or of the background."""
    z = np.where(a["mask"][..., 0] > 0, a["Ds"][..., 0], np.inf)
    p = np.pad(z, 2, constant_values=np.inf)
    h, w = z.shape
    edge = np.zeros_like(z, bool)
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            other = p[2 + dy : 2 + dy + h, 2 + dx : 2 + dx + w]
            with np.errstate(invalid="ignore"):
                edge |= ~(np.abs(other - z) <= 0.05 * z)
    return edge


def test_export_then_ingest_gives_back_the_rendered_geometry(rendered):
    """Ps and Ds within the 16-bit depth quantisation (1 mm), Ns within 2 degrees
    (median) away from depth edges, masks equal away from edges."""
    ours, theirs = samples(rendered / "ds"), samples(rendered / "rs")
    assert ours.keys() == theirs.keys() and len(ours) == 3
    for key, (a, _, meta) in ours.items():
        b, photo, info = theirs[key]
        assert info["effect"] == "rs" and info["camera"]["K"] == meta["camera"]["K"]
        both = (a["mask"][..., 0] > 0) & (b["mask"][..., 0] > 0)
        lost = (a["mask"][..., 0] > 0) & ~both
        assert both.mean() > 0.5 and not (lost & ~near_edges(a)).any()  # only at edges
        half = 2.0**-10  # both are stored as half floats: one ulp apart at most
        Pa, Pb, Da = a["Ps"][both], b["Ps"][both], a["Ds"][both]
        assert np.all(np.abs(b["Ds"][both] - Da) <= 0.5e-3 + half * Da)
        scale = np.abs(Pa) / np.maximum(Da, 1e-6)  # |x| / z per axis
        assert np.all(np.abs(Pb - Pa) <= 0.5e-3 * scale + half * np.abs(Pa) + 1e-6)
        cos = np.clip(np.sum(a["Ns"][both] * b["Ns"][both], -1), -1, 1)
        assert np.median(np.degrees(np.arccos(cos))) <= 2.0
        np.testing.assert_allclose(np.linalg.norm(b["Ns"][both], axis=-1), 1, atol=1e-3)
        assert np.all(np.sum(b["Ns"][both] * b["Ps"][both], -1) < 0)
        assert photo.shape == (48, 48, 3) and photo.max() > 0
        assert (
            info["capture"]["rgb"]["file"] == f"{key}.png"
            and len(info["capture"]["depth"]["sha256"]) == 64
        )
    assert verify(rendered / "rs", show_progress=False) == []


@pytest.mark.heavy
def test_the_middlebury_motorcycle_ingests_into_healthy_normals(tmp_path):
    """skimage's Middlebury 2014 pair with its ground-truth disparity (f 994.978 px, principal
    point (311.193, 254.877), doffs 31.086 px, baseline 193.001 mm): unit normals facing the
    camera, invalid disparities masked, the floor's normals those of a plane fitted to its
    points, and a sample that passes verify."""
    from skimage import data

    left, _, disp = data.stereo_motorcycle()
    seq = tmp_path / "cap" / "motorcycle"
    (seq / "rgb").mkdir(parents=True)
    (seq / "depth").mkdir()
    Image.fromarray(left).save(seq / "rgb" / "left.png")
    np.save(seq / "depth" / "left.npy", np.asarray(disp, np.float32))
    result = cli("ingest", "rgbd", tmp_path / "cap", "--out", tmp_path / "rs", "--disparity",
                 "--intrinsics", "994.978,994.978,311.193,254.877", "--stereo-baseline", "0.193001",
                 "--doffs", "31.086", "--split-by", "frame", "--val-fraction", "0",
                 "--max-depth", "50")  # fmt: skip
    assert result.exit_code == 0, result.output
    ((a, photo, meta),) = samples(tmp_path / "rs").values()
    m = a["mask"][..., 0] > 0
    invalid = ~np.isfinite(disp) | (disp <= 0)
    assert invalid.any() and not m[invalid].any()
    assert m.mean() > 0.5
    Ns, Ps = a["Ns"][m], a["Ps"][m]
    np.testing.assert_allclose(np.linalg.norm(Ns, axis=-1), 1, atol=1e-3)
    assert np.all(np.sum(Ns * Ps, -1) < 0)
    # The floor: the bottom rows in front of the bike, fitted by a plane through its points.
    floor = np.zeros_like(m)
    floor[455:495, 20:140] = True
    floor &= m
    P = a["Ps"][floor].astype(np.float64)
    normal = np.linalg.svd(P - P.mean(0))[2][-1]
    normal *= -np.sign(normal @ P.mean(0))
    angles = np.degrees(np.arccos(np.clip(a["Ns"][floor] @ normal, -1, 1)))
    assert floor.sum() > 500 and np.median(angles) < 10, np.median(angles)
    assert verify(tmp_path / "rs", show_progress=False) == []
    assert photo.shape == left.shape and meta["capture"]["disparity"] is True


@pytest.mark.heavy
def test_an_rs_network_trains_resumes_and_evaluates(rendered, tmp_path):
    from dsgen.effects import EFFECTS
    from dsgen.learn.model import DeepShader, parameter_count

    layout = EFFECTS["rs"].layout
    net = DeepShader(layout.in_channels, layout.out_channels, 16, 5, 5)
    assert abs(parameter_count(net) - 370_000) / 370_000 < 0.01  # Table 1: about 370 K
    run = tmp_path / "run"
    args = ("train", rendered / "rs", "--out", run, "--batch-size", "2", "--crop", "32")
    assert cli(*args, "--steps", "2").exit_code == 0
    more = cli(*args, "--steps", "4", "--resume")
    assert more.exit_code == 0 and "step 4" in more.output, more.output
    assert json.loads((run / "config.json").read_text())["augment"] == "none"  # light is fixed
    done = cli("evaluate", run, rendered / "rs", "--split", "train", "--baseline", "trivial")
    assert done.exit_code == 0, done.output


def test_rs_refuses_rotations_flips_and_rendering(rendered, tmp_path):
    import shutil

    shutil.copytree(rendered / "rs", tmp_path / "rs")
    refused = cli("augment", tmp_path / "rs")
    assert refused.exit_code == 2 and "light fixed in camera space" in refused.output
    online = cli("train", tmp_path / "rs", "--out", tmp_path / "r", "--augment", "online")
    assert online.exit_code == 2 and "--augment none" in online.output
    allowed = cli("augment", tmp_path / "rs", "--allow-capture-transforms")
    assert allowed.exit_code == 0, allowed.output
    render = cli("render", "--effect", "rs", "--out", tmp_path / "x")
    assert render.exit_code == 2 and "dsgen ingest rgbd" in render.output
    assert not (tmp_path / "x").exists()


def test_bad_captures_are_one_line(tmp_path):
    (tmp_path / "cap" / "rgb").mkdir(parents=True)
    (tmp_path / "cap" / "depth").mkdir()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "cap/rgb/a.png")
    Image.fromarray(np.zeros((8, 8), np.uint16)).save(tmp_path / "cap/depth/a.png")
    for args, message in (
        ((), "no intrinsics"),
        (("--intrinsics", "1,2,3"), "expected fx,fy,cx,cy"),
        (("--intrinsics", "1,1,4,4", "--disparity"), "--disparity needs --stereo-baseline"),
        (("--intrinsics", "1,1,4,4", "--split-by", "scene"), "--split-by must be"),
    ):
        result = cli("ingest", "rgbd", tmp_path / "cap", "--out", tmp_path / "o", *args)
        assert result.exit_code == 2 and message in result.output, result.output
        assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_sequences_split_whole_and_crops_resize_with_their_intrinsics(rendered, tmp_path):
    """Two sequences: --test garden puts all of garden's frames in test and none in train;
    --crop 40 --res 20 keeps the back-projection consistent (Ps projects through the stored K
    to its pixel centre) and the normals unit and facing the camera."""
    from dsgen.camera import project

    two = tmp_path / "two"
    ok = cli("render", "--effect", "ao", "--scenes", "courtyard,garden", "--views", "2",
             "--val-fraction", "0", "--test-views", "2", "--res", "48", "--spp", "2",
             "--test-spp", "2", "--attributes", "all", "--out", two)  # fmt: skip
    assert ok.exit_code == 0, ok.output
    assert cli("export-rgbd", two, "--out", tmp_path / "cap").exit_code == 0
    assert sorted(p.name for p in (tmp_path / "cap").iterdir()) == ["courtyard", "garden"]
    done = cli("ingest", "rgbd", tmp_path / "cap", "--out", tmp_path / "rs", "--test",
               "garden", "--val-fraction", "0", "--crop", "40", "--res", "20", "--max-depth",
               "60")  # fmt: skip
    assert done.exit_code == 0, done.output
    got = samples(tmp_path / "rs")
    splits = {key: meta["split"] for key, (_, _, meta) in got.items()}
    assert {k for k, s in splits.items() if s == "test"} == {"garden-000000", "garden-000001"}
    assert {k for k, s in splits.items() if s == "train"} == {
        "courtyard-000000",
        "courtyard-000001",
    }
    for a, photo, meta in got.values():
        assert photo.shape == (20, 20, 3)
        m = a["mask"][..., 0] > 0
        rows, cols = np.nonzero(m)
        uv = project(np.array(meta["camera"]["K"]), a["Ps"][m].astype(np.float64))
        np.testing.assert_allclose(uv[:, 0], cols + 0.5, atol=2e-2)
        np.testing.assert_allclose(uv[:, 1], rows + 0.5, atol=2e-2)
        np.testing.assert_allclose(np.linalg.norm(a["Ns"][m], axis=-1), 1, atol=1e-3)
        assert np.all(np.sum(a["Ns"][m] * a["Ps"][m], -1) < 0)


def test_an_ingest_reruns_as_a_no_op_and_refuses_another_into_its_folder(rendered, tmp_path):
    import shutil

    shutil.copytree(rendered / "rs", tmp_path / "rs")  # with its capture: ingest.json's src
    shutil.copytree(rendered / "cap", tmp_path / "cap")  # is relative, so both move together
    before = {p: p.read_bytes() for p in sorted((tmp_path / "rs").rglob("*.tar"))}
    same = cli("ingest", "rgbd", tmp_path / "cap", "--out", tmp_path / "rs", "--split-by",
               "frame", "--val-fraction", "0", "--max-depth", "60")  # fmt: skip
    assert same.exit_code == 0, same.output
    assert {p: p.read_bytes() for p in sorted((tmp_path / "rs").rglob("*.tar"))} == before
    other = cli("ingest", "rgbd", tmp_path / "cap", "--out", tmp_path / "rs", "--split-by",
                "frame", "--val-fraction", "0.5", "--max-depth", "60")  # fmt: skip
    assert other.exit_code == 2 and len(other.output.strip().splitlines()) == 1, other.output


@pytest.mark.parametrize(
    "args, message",
    [
        (("--test", "nowhere"), "--test names unknown sequences ['nowhere']"),
        (("--crop", "100"), "--crop 100 exceeds the 48x48 frame"),
        (("--min-depth", "5", "--max-depth", "1"), "0 < min < max"),
        (("--depth-scale", "0"), "--depth-scale must be finite and > 0"),
        (("--val-fraction", "1"), "--val-fraction must be in [0, 1)"),
        (("--shard-size", "0"), "--shard-size must be >= 1"),
        (("--res", "4"), "--res must be >= 8 pixels"),
    ],
)
def test_bad_ingest_options_are_one_line_and_write_nothing(rendered, tmp_path, args, message):
    result = cli("ingest", "rgbd", rendered / "cap", "--out", tmp_path / "o", *args)
    assert result.exit_code == 2 and message in result.output, result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_bad_captures_and_exports_are_one_line(rendered, tmp_path):
    (tmp_path / "empty").mkdir()
    ds, export = rendered / "ds", "export-rgbd"
    cases = [
        (("ingest", "rgbd", tmp_path / "empty", "--out", tmp_path / "o"), "holds no RGB-D"),
        (("ingest", "rgbd", tmp_path / "nope", "--out", tmp_path / "o"), "is not a folder"),
        ((export, ds, "--out", rendered / "cap"), "is not empty"),
        ((export, ds, "--out", tmp_path / "x", "--colour", "F"), "stores no 'F'"),
        ((export, ds, "--out", tmp_path / "y", "--depth-scale", "1e5"), "lower --depth-scale"),
    ]
    for args, message in cases:
        result = cli(*args)
        assert result.exit_code == 2 and message in result.output, (args, result.output)
        assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists() and not (tmp_path / "x").exists()
    assert not (tmp_path / "y").exists() and not list(
        tmp_path.glob("*.tmp")
    )  # nothing half-written


def test_a_redwood_style_folder_of_jpeg_colour_and_millimetre_depth_ingests(rendered, tmp_path):
    """rgb/*.jpg beside depth/*.png (Redwood and ScanNet write JPEG colour, depth in mm) gives
    the same geometry as the TUM export it was made from."""
    src = next(p for p in (rendered / "cap").iterdir() if p.is_dir())
    seq = tmp_path / "redwood" / src.name
    (seq / "rgb").mkdir(parents=True)
    shutil.copytree(src / "depth", seq / "depth")
    for png in sorted((src / "rgb").glob("*.png")):
        Image.open(png).convert("RGB").save(
            seq / "rgb" / f"{png.stem}.jpg", quality=95, subsampling=0
        )
    intrinsics = json.loads((src / "intrinsics.json").read_text())
    shutil.copy(src / "intrinsics.json", seq / "intrinsics.json")
    done = cli("ingest", "rgbd", tmp_path / "redwood", "--out", tmp_path / "rs", "--split-by",
               "frame", "--val-fraction", "0", "--max-depth", "60")  # fmt: skip
    assert done.exit_code == 0, done.output
    ours, theirs = samples(tmp_path / "rs"), samples(rendered / "rs")
    assert ours.keys() == theirs.keys() and intrinsics["depth_scale"] == 1000
    for key, (a, photo, _) in ours.items():
        b, reference, _ = theirs[key]
        np.testing.assert_array_equal(a["Ps"], b["Ps"])
        np.testing.assert_array_equal(a["Ns"], b["Ns"])
        assert np.abs(photo - reference).mean() < 0.02  # JPEG's loss, nothing else


@pytest.mark.parametrize(
    "flag, value, message",
    [
        ("--normal-window", "0", "--normal-window must be > 0 metres, got 0.0"),
        ("--normal-window", "inf", "--normal-window must be > 0 metres, got inf"),
        ("--normal-smoothing", "-0.1", "--normal-smoothing must be >= 0 metres (0: none)"),
    ],
)
def test_bad_normal_windows_are_one_line_and_write_nothing(tmp_path, flag, value, message):
    (tmp_path / "cap" / "rgb").mkdir(parents=True)
    (tmp_path / "cap" / "depth").mkdir()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "cap/rgb/a.png")
    Image.fromarray(np.full((8, 8), 1000, np.uint16)).save(tmp_path / "cap/depth/a.png")
    result = cli("ingest", "rgbd", tmp_path / "cap", "--out", tmp_path / "o",
                 "--intrinsics", "8,8,4,4", flag, value)  # fmt: skip
    assert result.exit_code == 2 and message in result.output, result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
