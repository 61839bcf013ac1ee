"""dsgen's Mitsuba plugins on a Mitsuba XML scene: `dsgen_gbuffer` gives the buffers dsgen's
attribute pass gives for the same scene, and the reference integrators (dsgen_direct, dsgen_gi,
dsgen_do, dsgen_ibl) run the effects' own kernels, so `mi.render` agrees with `dsgen render`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from dsgen.camera import Camera, look_at
from dsgen.scene.model import Material, PointLight, Scene, SceneObject
from tests.helpers import ball, box, view_context

MATERIALS = [
    Material((0.6, 0.5, 0.4), (0.2, 0.2, 0.2), 32.0, (0.02, 0.01, 0.005)),
    Material((0.1, 0.5, 0.2), (0.4, 0.3, 0.2), 8.0),
    Material((0.7, 0.7, 0.7), (0.0, 0.0, 0.0), 1.0),
]
LIGHT = PointLight((1.5, 3.0, 2.0), (30.0, 25.0, 20.0))
CAMERA = Camera(look_at([-2.0, 1.6, 2.6], [0.2, 0.4, 0.0]), 50.0, 40, 30)


def scene() -> Scene:
    sphere = ball(0.5, [0.3, 0.5, 0.0], 3)
    return Scene(
        "xml",
        "test",
        [
            box((5, 0.2, 5), (0, -0.1, 0), "floor"),
            SceneObject("ball", np.asarray(sphere.vertices, float), np.asarray(sphere.faces)),
            box((0.6, 1.0, 0.6), (-0.8, 0.5, -0.6), "crate"),
        ],
    )


def rgb(name: str, value) -> str:
    return f'<rgb name="{name}" value="{", ".join(f"{v!r}" for v in value)}"/>'


def phong_xml(m: Material) -> str:
    return (
        f'<bsdf type="dsgen_phong">{rgb("rdiff", m.rdiff)}{rgb("rspec", m.rspec)}'
        f'<float name="rgloss" value="{m.rgloss}"/>{rgb("rscatt", m.rscatt)}</bsdf>'
    )


def write_xml(
    folder: Path, integrator: str, spp: int = 1, sampler: str = "", bsdf=phong_xml
) -> Path:
    """The scene as a Mitsuba XML file: PLY meshes (flat, as dsgen shades them) with materials
    (`bsdf(material)`, dsgen_phong by default), the point light, a perspective sensor showing
    CAMERA with `sampler` (default: independent) and `integrator`."""
    shapes = []
    for o, m in zip(scene().objects, MATERIALS, strict=True):
        path = folder / f"{o.name}.ply"
        trimesh.Trimesh(o.vertices, o.faces, process=False).export(path)
        shapes.append(
            f'<shape type="ply"><string name="filename" value="{path}"/>'
            f'<boolean name="face_normals" value="true"/>{bsdf(m)}</shape>'
        )
    count = f'<integer name="sample_count" value="{spp}"/>'
    sampler = sampler or f'<sampler type="independent">{count}</sampler>'
    matrix = " ".join(repr(float(v)) for v in CAMERA.mitsuba_to_world().ravel())
    text = f"""<scene version="3.0.0">
  {integrator}
  <sensor type="perspective">
    <float name="fov" value="{CAMERA.fov_deg}"/><string name="fov_axis" value="x"/>
    <transform name="to_world"><matrix value="{matrix}"/></transform>
    {sampler}
    <film type="hdrfilm"><integer name="width" value="{CAMERA.width}"/>
      <integer name="height" value="{CAMERA.height}"/><rfilter type="box"/></film>
  </sensor>
  <emitter type="point"><point name="position" x="{LIGHT.position[0]}" y="{LIGHT.position[1]}"
    z="{LIGHT.position[2]}"/>{rgb("intensity", LIGHT.intensity)}</emitter>
  {"".join(shapes)}
</scene>"""
    path = folder / "scene.xml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def dsgen_view(mi):
    """The same scene through dsgen's own attribute pass."""
    return view_context(scene(), CAMERA, LIGHT, MATERIALS, spp=1)


def test_gbuffer_of_an_xml_scene_equals_dsgen_render(tmp_path, mi, dsgen_view):
    import dsgen.render.plugins  # noqa: F401
    from dsgen.schema import ATTRIBUTES

    xml = write_xml(tmp_path, '<integrator type="dsgen_gbuffer"/>')
    loaded = mi.load_file(str(xml))
    integrator = loaded.integrator()
    image = np.array(mi.render(loaded))
    names = integrator.aov_names()
    assert image.shape == (CAMERA.height, CAMERA.width, len(names))
    ours = dsgen_view.attributes
    start = 0
    mask = ours["mask"][..., 0] > 0
    assert 0.3 < mask.mean() < 1
    for name in [n for n in ATTRIBUTES if ATTRIBUTES[n].filled_by == "attributes"]:
        b = ATTRIBUTES[name]
        assert names[start : start + b.channels] == b.exr_channels
        theirs = image[..., start : start + b.channels]
        start += b.channels
        if name == "mask":
            np.testing.assert_array_equal(theirs, ours["mask"])
            continue
        scale = max(float(np.abs(ours[name][mask]).max()), 1.0)
        np.testing.assert_allclose(theirs, ours[name], atol=2e-5 * scale, err_msg=name)
    assert start == len(names)


def test_gbuffer_renders_a_subset_and_any_bsdf(tmp_path, mi, dsgen_view):
    """`buffers` picks channels; a plain `diffuse` BSDF gives its reflectance as Rdiff and no
    specular lobe."""
    import dsgen.render.plugins  # noqa: F401

    integrator = (
        '<integrator type="dsgen_gbuffer">'
        '<string name="buffers" value="Ds,Rdiff,Rspec,mask"/></integrator>'
    )
    diffuse = '<bsdf type="diffuse"><rgb name="reflectance" value="0.25, 0.5, 0.75"/></bsdf>'
    xml = write_xml(tmp_path, integrator, bsdf=lambda m: diffuse)
    loaded = mi.load_file(str(xml))
    assert loaded.integrator().aov_names() == [
        "Ds", "Rdiff.R", "Rdiff.G", "Rdiff.B", "Rspec.R", "Rspec.G", "Rspec.B", "mask"
    ]  # fmt: skip
    image = np.array(mi.render(loaded))
    mask = image[..., 7] > 0
    np.testing.assert_allclose(image[..., 0], dsgen_view.attributes["Ds"][..., 0], atol=1e-4)
    np.testing.assert_allclose(image[mask][:, 1:4], [[0.25, 0.5, 0.75]] * int(mask.sum()))
    assert np.all(image[..., 4:7] == 0)


def test_bad_plugin_parameters_are_refused(mi):
    import dsgen.render.plugins  # noqa: F401

    for plugin, props, message in (
        ("dsgen_gbuffer", {"buffers": "Ps,F"}, "expected 'all' or names among"),
        ("dsgen_gi", {"radius": -1.0}, "dsgen_gi: radius must be > 0"),
        ("dsgen_do", {"envmap": "nowhere"}, "environment map 'nowhere' not found"),
    ):
        with pytest.raises(Exception, match=message):
            mi.load_dict({"type": plugin, **props})


def test_direct_integrator_at_pixel_centres_is_the_l_buffer(tmp_path, mi, dsgen_view):
    """One sample at each pixel centre (a non-jittered stratified sampler) of `dsgen_direct` is
    the attribute pass's L: one kernel for both."""
    import dsgen.render.plugins  # noqa: F401

    centres = (
        '<sampler type="stratified"><integer name="sample_count" value="1"/>'
        '<boolean name="jitter" value="false"/></sampler>'
    )
    xml = write_xml(tmp_path, '<integrator type="dsgen_direct"/>', sampler=centres)
    image = np.array(mi.render(mi.load_file(str(xml))))[..., :3]
    L = dsgen_view.attributes["L"]
    np.testing.assert_allclose(image, L, atol=1e-4 * max(L.max(), 1))


@pytest.mark.parametrize(
    "effect, integrator",
    [
        ("gi", '<integrator type="dsgen_gi"><float name="radius" value="2"/></integrator>'),
        ("do", '<integrator type="dsgen_do"><string name="envmap" value="sky"/></integrator>'),
        ("ibl", '<integrator type="dsgen_ibl"><string name="envmap" value="studio"/></integrator>'),
    ],
)
def test_reference_integrators_agree_with_the_effects(tmp_path, mi, effect, integrator):
    """mi.render with dsgen_gi / dsgen_do / dsgen_ibl on the XML scene and `dsgen render`'s
    reference of the same view agree within Monte Carlo error (mi.render spreads its samples
    over each pixel, dsgen puts them at the centre: the image means match)."""
    import dsgen.render.plugins  # noqa: F401
    from dsgen.effects import EFFECTS
    from dsgen.effects.base import make_params

    spp = 1024
    spec = EFFECTS[effect]
    renderer = spec.make_renderer(make_params(spec, {}))
    ours = renderer(view_context(scene(), CAMERA, LIGHT, MATERIALS, spp=spp)).reference
    xml = write_xml(tmp_path, integrator, spp)
    theirs = np.array(mi.render(mi.load_file(str(xml)), seed=3))[..., :3]
    a, b = ours.reshape(-1, 3).mean(0), theirs.reshape(-1, 3).mean(0)
    assert a.min() > 0
    np.testing.assert_allclose(b, a, rtol=0.02)  # measured: within 0.7 % at 1024 spp


def test_dof_is_dsgen_direct_through_mitsubas_thinlens_sensor(tmp_path, mi, dsgen_view):
    """The dof reference (direct light through dsgen's thin lens) and mi.render of dsgen_direct
    with a `thinlens` sensor of the same aperture and focus agree: per pixel within noise."""
    import dsgen.render.plugins  # noqa: F401
    from dsgen.render.estimate import estimate
    from dsgen.render.film import ThinLens
    from dsgen.render.shading import shade

    radius, focus = 0.4, 2.5
    radiance = shade(dsgen_view.rs, dsgen_view.table, LIGHT)
    ours = estimate(CAMERA, dsgen_view.rs.mi_scene, radiance, 1024, 0, ThinLens(radius, focus))
    xml = write_xml(tmp_path, '<integrator type="dsgen_direct"/>', 1024)
    lens = (f'<sensor type="thinlens"><float name="aperture_radius" value="{radius}"/>'
            f'<float name="focus_distance" value="{focus}"/>')  # fmt: skip
    xml.write_text(xml.read_text().replace('<sensor type="perspective">', lens))
    theirs = np.array(mi.render(mi.load_file(str(xml)), seed=5))[..., :3]
    sharp = dsgen_view.attributes["L"]
    assert np.abs(ours - sharp).mean() > 3 * np.abs(ours - theirs).mean()  # blurred, alike
    np.testing.assert_allclose(theirs.mean((0, 1)), ours.mean((0, 1)), rtol=0.02)


def test_scenes_the_plugins_cannot_read_are_refused_clearly(tmp_path, mi):
    """No point emitter for the direct light, or a sensor that is not a centred perspective
    one: one error naming what is missing, not a wrong image."""
    import dsgen.render.plugins  # noqa: F401

    xml = write_xml(tmp_path, '<integrator type="dsgen_direct"/>')
    text = xml.read_text()
    start = text.index('<emitter type="point">')
    xml.write_text(text[:start] + text[text.index("</emitter>") + len("</emitter>") :])
    assert "no point emitter" in failure(lambda: mi.render(mi.load_file(str(xml))))
    ortho = write_xml(tmp_path, '<integrator type="dsgen_gbuffer"/>')
    fov = '<float name="fov" value="50.0"/><string name="fov_axis" value="x"/>'
    text = ortho.read_text().replace('type="perspective"', 'type="orthographic"')
    ortho.write_text(text.replace(fov, ""))
    assert "expected a 'perspective' sensor" in failure(lambda: mi.render(mi.load_file(str(ortho))))


def failure(call) -> str:
    """The messages of the exception `call` raises and of its causes (mi.render wraps the
    integrator's ValueError in a RuntimeError)."""
    with pytest.raises(Exception) as caught:
        call()
    e, messages = caught.value, []
    while e is not None:
        messages.append(str(e))
        e = e.__cause__ or e.__context__
    return " | ".join(messages)


def test_render_raises_the_plugins_message_first_and_metal_is_refused(tmp_path, mi):
    """plugins.render gives the integrator's ValueError itself (mi.render wraps it); a conductor
    BSDF, which has no diffuse lobe and would shade black, is refused naming its shape, also
    inside twosided or bumpmap; a twosided diffuse one renders."""
    from dsgen.render import plugins

    xml = write_xml(tmp_path, '<integrator type="dsgen_direct"/>')
    text = xml.read_text()
    start = text.index('<emitter type="point">')
    xml.write_text(text[:start] + text[text.index("</emitter>") + len("</emitter>") :])
    with pytest.raises(ValueError, match="^the scene has no point emitter"):
        plugins.render(mi.load_file(str(xml)))
    metal = write_xml(tmp_path, '<integrator type="dsgen_direct"/>',
                      bsdf=lambda m: '<bsdf type="conductor"/>')  # fmt: skip
    with pytest.raises(ValueError, match="has a 'conductor' BSDF with no diffuse lobe"):
        plugins.render(mi.load_file(str(metal)))
    wrapped = {
        "twosided": '<bsdf type="twosided"><bsdf type="roughconductor"/></bsdf>',
        "bumpmap": '<bsdf type="bumpmap"><texture type="checkerboard"/>'
        '<bsdf type="conductor"/></bsdf>',
    }
    for name, xml_bsdf in wrapped.items():
        hidden = write_xml(tmp_path, '<integrator type="dsgen_direct"/>', bsdf=lambda m: xml_bsdf)  # noqa: B023
        with pytest.raises(ValueError, match=f"has a '{name}' BSDF with no diffuse lobe"):
            plugins.render(mi.load_file(str(hidden)))
    two = '<bsdf type="twosided"><bsdf type="diffuse"/></bsdf>'
    diffuse = write_xml(tmp_path, '<integrator type="dsgen_direct"/>', bsdf=lambda m: two)
    assert np.array(plugins.render(mi.load_file(str(diffuse)))).mean() > 0
