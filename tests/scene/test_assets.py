"""Real assets nobody here made (pybullet_data's OBJ models): their vertex normals, UVs, textures
and materials reach the buffers; smooth normals from a crease angle; recipe options refused
clearly; every effect renders the 125 k-triangle monastery with every invariant holding."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from dsgen.camera import Camera, look_at
from dsgen.scene import recipe
from dsgen.scene.model import Material, PointLight, SceneError
from tests.helpers import view_context

pybullet_data = pytest.importorskip("pybullet_data")
DATA = Path(pybullet_data.getDataPath())
EXAMPLES = Path(__file__).parents[2] / "scenes" / "examples"


def write(folder: Path, name: str, mesh: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(f'name = "{name}"\nsplit = "test"\n\n[[mesh]]\n{mesh}\n')
    return path


def load(folder: Path, name: str, mesh: str):
    return recipe.load(recipe.parse(write(folder, name, mesh)))


def view_of(scene, width: int = 64):
    """A camera looking at the scene's centre from outside its box, and a light above it."""
    lo, hi = scene.bounds
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    camera = Camera(look_at(centre + np.array([0.35, 0.4, 1.0]) * size, centre), 50.0, width, width)
    light = PointLight(tuple(centre + size), (2.0 * size**2,) * 3)
    grey = Material((0.5, 0.5, 0.5), (0.0, 0.0, 0.0), 1.0)
    return camera, light, [o.material or grey for o in scene.objects]


def sphere_error_deg(scene) -> np.ndarray:
    """Angles between Nw and the analytic normal of the unit sphere, at visible pixels."""
    camera, light, materials = view_of(scene)
    a = view_context(scene, camera, light, materials, spp=1).attributes
    m = a["mask"][..., 0] > 0
    world = a["Ps"][m] @ camera.rotation.T + camera.origin
    v = np.concatenate([o.vertices for o in scene.objects])
    radial = world - (v.max(0) + v.min(0)) / 2
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip((a["Nw"][m] * radial).sum(1), -1, 1)))


def test_sphere_smooth_keeps_its_file_normals(tmp_path, mi):
    """sphere_smooth.obj's vertex normals, interpolated, are the sphere's within 1 degree
    everywhere visible; flat shading is off by several degrees; smooth normals computed from
    the faces alone are as good."""
    mesh = 'package = "pybullet_data"\npath = "sphere_smooth.obj"'
    file = sphere_error_deg(load(tmp_path, "a", mesh))
    flat = sphere_error_deg(load(tmp_path, "b", mesh + '\nnormals = "flat"'))
    computed = sphere_error_deg(load(tmp_path, "c", mesh + '\nnormals = "smooth"'))
    assert len(file) > 500
    assert file.max() < 1.0 and computed.max() < 1.0, (file.max(), computed.max())
    assert flat.max() > 3.0 and np.median(flat) > 1.0


def bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup with repeat, texel centres at (i + 0.5) / size, v up (row 0 at v = 1)."""
    h, w = image.shape[:2]
    x, y = u * w - 0.5, (1 - v) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    px = lambda i, j: image[i % h, j % w]  # noqa: E731
    top = px(y0, x0) * (1 - fx) + px(y0, x0 + 1) * fx
    bottom = px(y0 + 1, x0) * (1 - fx) + px(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bottom * fy


def test_the_ducks_rdiff_is_its_texture_at_the_hits_uv(tmp_path, mi):
    """duck.obj's MTL names duckCM.png: Rdiff equals that image (sRGB to linear, as PIL reads
    it) sampled bilinearly at the UV Mitsuba interpolates at each pixel's hit."""
    from PIL import Image

    from dsgen.render.film import pixel_centre_rays
    from dsgen.scene.textures import srgb_to_linear

    scene = load(tmp_path, "duck", 'package = "pybullet_data"\npath = "duck.obj"\n'
                 'material = "asset"\ntexture = "asset"')  # fmt: skip
    (duck,) = scene.objects
    assert duck.texture.path.endswith("duckCM.png") and duck.material.rdiff == (1.0, 1.0, 1.0)
    assert duck.texture.sha256 == hashlib.sha256((DATA / "duckCM.png").read_bytes()).hexdigest()
    camera, light, materials = view_of(scene)
    ctx = view_context(scene, camera, light, materials, spp=1)
    si = ctx.rs.mi_scene.ray_intersect(pixel_centre_rays(camera))
    uv = np.array(si.uv).T.reshape(camera.height, camera.width, 2)
    m = ctx.attributes["mask"][..., 0] > 0
    image = srgb_to_linear(np.asarray(Image.open(DATA / "duckCM.png").convert("RGB")) / 255.0)
    want = bilinear(image, uv[m][:, 0].astype(np.float64), uv[m][:, 1].astype(np.float64))
    np.testing.assert_allclose(ctx.attributes["Rdiff"][m], want, atol=2e-3)
    assert np.ptp(want, axis=0).max() > 0.3  # the texture varies over the view


def test_a_sample_names_its_texture_and_random_modes_keep_the_papers_protocol(tmp_path, mi):
    """A rendered sample's json names the texture file and its sha256; texture = "random"
    box-maps pool textures over the same mesh and material = "random" samples colours."""
    from dsgen.pipeline.run import render_dataset
    from dsgen.storage.shards import read_samples
    from tests.helpers import tiny

    duck = write(tmp_path, "d", 'package = "pybullet_data"\npath = "duck.obj"\n'
                 'texture = "asset"')  # fmt: skip
    cfg = tiny(duck, "ao", test_views=1, test_spp=2)
    render_dataset(cfg, tmp_path / "ds", show_progress=False)
    ((key, members),) = list(read_samples(next((tmp_path / "ds").glob("*/*.tar"))))
    meta = json.loads(members["json"])
    (texture,) = meta["recipe"]["textures"].values()
    assert texture == {"file": "duckCM.png", "sha256": hashlib.sha256(
        (DATA / "duckCM.png").read_bytes()).hexdigest()}  # fmt: skip
    (material,) = meta["materials"]
    assert material["texture"] == -1 and material["rdiff"] != [1.0, 1.0, 1.0]  # random colour


SPHERE = 'package = "pybullet_data"\npath = "sphere_smooth.obj"\n'


@pytest.mark.parametrize(
    "mesh, message",
    [
        ('package = "no_such_xyz"\npath = "a.obj"', "package 'no_such_xyz' is not installed"),
        (SPHERE + 'normals = "bumpy"', "normals must be one of"),
        (SPHERE + 'material = "shiny"', "material must be a table or one of"),
        (SPHERE + "crease = 200", "crease must be in [0, 180]"),
        (SPHERE + "colour = 1", "unknown keys ['colour']"),
        (SPHERE + 'texture = "asset"', "has no base-colour texture"),
    ],
)
def test_bad_mesh_options_are_one_clear_error(tmp_path, mesh, message):
    with pytest.raises(SceneError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load(tmp_path, "bad", mesh)


def test_gltf_metallic_roughness_maps_to_phong(tmp_path):
    """A glTF's baseColorFactor, metallic and roughness become Rdiff, Rspec, Rgloss by the
    documented mapping, energy conserving; its normals and UVs are kept."""
    from dsgen.scene.meshes import phong_of_pbr

    sphere = trimesh.creation.uv_sphere(1.0, count=[16, 16])
    pbr = trimesh.visual.material.PBRMaterial(
        baseColorFactor=[200, 100, 50, 255], metallicFactor=0.25, roughnessFactor=0.5
    )
    uv = np.random.default_rng(0).random((len(sphere.vertices), 2))
    sphere.visual = trimesh.visual.TextureVisuals(uv=uv, material=pbr)
    sphere.export(tmp_path / "ball.glb", include_normals=True)
    scene = load(tmp_path, "g", 'path = "ball.glb"\nmaterial = "asset"')
    (ball,) = scene.objects
    want = phong_of_pbr(np.array([200, 100, 50]) / 255.0, 0.25, 0.5)
    np.testing.assert_allclose(ball.material.rdiff, want.rdiff, atol=1e-3)
    np.testing.assert_allclose(ball.material.rspec, want.rspec, atol=1e-3)
    assert ball.material.rgloss == pytest.approx(2 / 0.25**2 - 2)  # alpha = roughness^2
    assert np.all(np.add(ball.material.rdiff, ball.material.rspec) <= 1 + 1e-9)
    assert ball.uv is not None and ball.normals is not None


def test_obj_materials_keep_energy(tmp_path):
    """The monastery's MTL has Kd 0.64 beside Ks 0.5: both are scaled so Rdiff + Rspec = 1."""
    from dsgen.scene.meshes import conserving

    m = conserving([0.64] * 3, [0.5] * 3, 96.0)
    assert m.rdiff[0] + m.rspec[0] == pytest.approx(1.0)
    assert m.rdiff[0] / m.rspec[0] == pytest.approx(0.64 / 0.5)


@pytest.fixture(scope="module")
def monastery(mi):
    scene = recipe.load(recipe.parse(EXAMPLES / "monastery.toml"))
    from dsgen.render.geometry import RenderScene
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    rs = RenderScene(scene)
    cfg = ViewConfig(width=24, height=24)
    return scene, [sample_view(scene, i, 0, cfg, rs.probe, SurfaceSampler(scene)) for i in (0, 1)]


@pytest.mark.heavy
def test_the_monastery_is_a_real_asset(monastery):
    scene, _ = monastery
    assert scene.triangles > 120_000 and len(scene.objects) > 50
    assert all(o.normals is not None and o.material is not None for o in scene.objects)


@pytest.mark.heavy
@pytest.mark.parametrize("effect", ["ao", "gi", "dof", "mb", "sss", "aa", "multi", "ibl", "do"])
def test_every_effect_renders_the_monastery_with_every_invariant(monastery, effect):
    """Smooth normals on a real model keep every attribute invariant (Ns . Ps < 0 by the bending
    rule), and each effect's reference is finite and in its range."""
    from dsgen.datasets.checks import check_sample
    from dsgen.effects import EFFECTS
    from dsgen.effects.base import make_params
    from tests.render.test_attributes import check_invariants

    scene, views = monastery
    spec = EFFECTS[effect]
    params = {"moving": "1", "length": "4"} if effect == "mb" else {}
    renderer = spec.make_renderer(make_params(spec, params))
    for view in views:
        ctx = view_context(scene, view.camera, view.light, view.materials, spp=4)
        check_invariants(ctx.attributes, view.camera)
        out = renderer(ctx)
        arrays = {**ctx.attributes, **out.attributes}
        arrays.pop("object")
        assert check_sample(arrays, out.reference, spec.reference) == []


@pytest.mark.heavy
def test_the_example_recipes_render_as_documented(tmp_path):
    """`dsgen render --scenes scenes/examples/monastery.toml` (and the duck) as the README shows."""
    from typer.testing import CliRunner

    from dsgen.cli import app

    for name in ("monastery", "duck"):
        args = ["render", "--effect", "ao", "--scenes", str(EXAMPLES / f"{name}.toml"),
                "--test-views", "1", "--res", "16", "--test-spp", "4", "--out",
                str(tmp_path / name)]  # fmt: skip
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 0, result.output
        assert "test 1 samples" in result.output


def test_a_mitsuba_xml_scene_keeps_normals_uvs_and_its_bitmap(tmp_path, mi):
    """A Mitsuba XML scene's mesh keeps its vertex normals, UVs and `diffuse` bitmap: dsgen's
    buffers of it equal what Mitsuba itself evaluates there (`dsgen_gbuffer` on the same XML:
    the bitmap through Mitsuba's own texture lookup)."""
    import dsgen.render.plugins  # noqa: F401
    from dsgen.render.sensor import sensor_dict

    xml = tmp_path / "duck.xml"
    xml.write_text(f"""<scene version="3.0.0">
  <shape type="obj" id="duck"><string name="filename" value="{DATA / "duck.obj"}"/>
    <bsdf type="diffuse"><texture type="bitmap" name="reflectance">
      <string name="filename" value="{DATA / "duckCM.png"}"/></texture></bsdf></shape>
</scene>""")
    scene = load(tmp_path, "x", f'path = "{xml.name}"\ntexture = "asset"\n'
                 "material = { rdiff = [1.0, 1.0, 1.0] }")  # fmt: skip
    (duck,) = scene.objects
    assert duck.normals is not None and duck.uv is not None and duck.texture is not None
    camera, light, materials = view_of(scene)
    ours = view_context(scene, camera, light, materials, spp=1).attributes
    theirs_scene = mi.load_dict({
        "type": "scene",
        "duck": {"type": "obj", "filename": str(DATA / "duck.obj"), "bsdf": {
            "type": "diffuse",
            "reflectance": {"type": "bitmap", "filename": str(DATA / "duckCM.png")}}},
        "light": {"type": "point", "position": list(light.position),
                  "intensity": {"type": "rgb", "value": list(light.intensity)}},
        "sensor": sensor_dict(camera),
    })  # fmt: skip
    gbuffer = mi.load_dict({"type": "dsgen_gbuffer", "buffers": "Ns,Rdiff,mask"})
    theirs = np.array(mi.render(theirs_scene, integrator=gbuffer))
    m = (ours["mask"][..., 0] > 0) & (theirs[..., 6] > 0)
    assert m.mean() > 0.1
    np.testing.assert_allclose(ours["Ns"][m], theirs[..., 0:3][m], atol=2e-3)
    np.testing.assert_allclose(ours["Rdiff"][m], theirs[..., 3:6][m], atol=2e-3)


def test_a_mitsuba_xml_bitmap_untextured_keeps_the_grey_of_an_asset_without_colours(tmp_path, mi):
    """material = "asset" with texture = "none" on a Mitsuba XML mesh whose only colour is its
    bitmap: the grey of an asset without a material (its rdiff was None, which no view renders)."""
    xml = tmp_path / "duck.xml"
    xml.write_text(f"""<scene version="3.0.0">
  <shape type="obj" id="duck"><string name="filename" value="{DATA / "duck.obj"}"/>
    <bsdf type="diffuse"><texture type="bitmap" name="reflectance">
      <string name="filename" value="{DATA / "duckCM.png"}"/></texture></bsdf></shape>
</scene>""")
    mesh = f'path = "{xml.name}"\nmaterial = "asset"\ntexture = "none"'
    (duck,) = load(tmp_path, "x", mesh).objects
    assert duck.texture_mode == "none" and duck.texture is None
    assert duck.material == Material((0.5, 0.5, 0.5), (0.0, 0.0, 0.0), 1.0)


def test_texture_modes_are_chosen_independently_of_materials(tmp_path):
    """material = "asset" with texture = "random" keeps the asset's colours under pool
    textures drawn per view; a fixed table keeps no texture unless asked, as before."""
    from dsgen.views import ViewConfig, view_material

    cfg = ViewConfig(textures=4, texture_prob=1.0)
    rng = np.random.default_rng(0)
    (asset,) = load(tmp_path, "a", SPHERE + 'material = "asset"\ntexture = "random"').objects
    m = view_material(asset, rng, cfg)
    assert m.texture >= 0 and m.rdiff == asset.material.rdiff
    table = SPHERE + "material = { rdiff = [0.2, 0.3, 0.4] }"
    (fixed,) = load(tmp_path, "b", table).objects
    assert fixed.texture_mode == "none" and view_material(fixed, rng, cfg).texture == -1
    (randomised,) = load(tmp_path, "c", SPHERE).objects
    assert randomised.texture_mode == "random" and randomised.material is None
