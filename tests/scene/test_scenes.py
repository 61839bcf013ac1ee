"""Recipes: parsing, axis conversion, fixed cameras and lights, and every recipe error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dsgen.camera import look_at
from dsgen.scene.model import SceneError
from dsgen.scene.recipe import load, parse
from dsgen.views import SurfaceSampler, ViewConfig, sample_view

EXAMPLE = Path(__file__).resolve().parents[2] / "scenes" / "examples" / "wall.toml"


def test_z_up_recipe_is_converted_to_y_up():
    scene = load(parse(EXAMPLE))
    ground, wall = scene.objects
    lo, hi = wall.vertices.min(0), wall.vertices.max(0)
    # Blender (x, y, z) -> ours (x, z, -y): the wall at y = 1.0 +- 0.15 stands at z = -1.0.
    np.testing.assert_allclose([lo[1], hi[1]], [0.0, 2.5], atol=1e-9)  # height is now +Y
    np.testing.assert_allclose([lo[2], hi[2]], [-1.15, -0.85], atol=1e-9)
    assert np.isclose(ground.vertices[:, 1].max(), 0.0)
    assert scene.cameras[0].origin == (0.0, 1.6, 4.0)
    assert scene.cameras[0].up == (0.0, 1.0, 0.0)
    assert scene.light.position == (2.0, 4.0, 2.0)
    assert wall.material.rdiff == (0.8, 0.8, 0.8) and ground.material is None


def test_recipe_cameras_and_light_are_used_for_every_view():
    scene = load(parse(EXAMPLE))

    class probe:
        """Fixed cameras and light need no probing."""

        def view(camera):
            raise AssertionError("fixed cameras are not probed")

        def lit(camera, position):
            raise AssertionError("a fixed light is not probed")

    cfg = ViewConfig(width=8, height=8)
    a = sample_view(scene, 0, 0, cfg, probe, SurfaceSampler(scene))
    b = sample_view(scene, 5, 0, cfg, probe, SurfaceSampler(scene))
    expected = look_at((0.0, 1.6, 4.0), (0.0, 1.0, -1.0), (0.0, 1.0, 0.0))
    np.testing.assert_allclose(a.camera.to_world, expected)
    np.testing.assert_allclose(b.camera.to_world, expected)
    assert a.light == b.light == scene.light
    assert a.materials[1] == scene.objects[1].material  # fixed material kept
    assert a.materials[0] != b.materials[0]  # sampled material varies per view


@pytest.mark.parametrize(
    "text, message",
    [
        ('name = "x"\nsplit = "train"\nbogus = 1\n', "unknown keys ['bogus']"),
        ('name = "x"\nsplit = "val"\ngenerator = "nave"\n', "split must be one of"),
        ('name = "x"\nup_axis = "x"\ngenerator = "nave"\n', "up_axis must be 'y' or 'z'"),
        ('name = "x"\n', "exactly one of 'generator' or [[mesh]]"),
        ('generator = "nave"\n[[mesh]]\npath = "a.obj"\n', "exactly one of"),
        ("[[mesh]]\nmaterial = {}\n", "mesh 0 has no 'path'"),
        ('[[mesh]]\npath = "a.obj"\nmaterial = { rgloss = -1 }\n', "rgloss must be a number >= 0"),
        ('[[mesh]]\npath = "a.obj"\nmaterial = { shiny = 1 }\n', "unknown material keys ['shiny']"),
        ('[[mesh]]\npath = "a.obj"\nmaterial = { rdiff = [1, 2] }\n', "rdiff must be a list of 3"),
        (
            'generator = "nave"\n[[camera]]\norigin = [0, 0, 0]\ntarget = [0, 0, 1]\nfov = 200\n',
            "fov must be in (0, 180)",
        ),
        (
            'generator = "nave"\n[[camera]]\norigin = [0, 0]\ntarget = [0, 0, 1]\n',
            "camera 0 origin must be a list of 3",
        ),
        ("name = [\n", "cannot read scene recipe"),
    ],
)
def test_bad_recipes_name_the_bad_value(tmp_path, text, message):
    path = tmp_path / "r.toml"
    path.write_text(text)
    with pytest.raises(SceneError) as e:
        parse(path)
    assert message in str(e.value)


def test_unknown_generator_lists_known_ones(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text('name = "r"\ngenerator = "castle"\n')
    with pytest.raises(SceneError, match="unknown generator 'castle'; known: boulders, courtyard"):
        load(parse(path))


def test_built_in_recipes_cover_every_generator_in_its_split():
    from dsgen.scene.generators import GENERATORS
    from dsgen.scene.recipe import builtin_recipes

    recipes = builtin_recipes()
    assert sorted(r.generator for r in recipes.values()) == sorted(GENERATORS)
    for r in recipes.values():
        assert r.split == GENERATORS[r.generator].split, r.name
    assert [r.split for r in recipes.values()].count("test") == 4


def test_glb_with_several_geometries_gives_one_object_each(tmp_path):
    import trimesh

    from dsgen.scene.meshes import load_file

    a = trimesh.creation.box((1, 1, 1))
    b = trimesh.creation.icosphere(1, 0.5)
    scene = trimesh.Scene()
    scene.add_geometry(a, node_name="crate", geom_name="crate")
    scene.add_geometry(
        b,
        node_name="ball",
        geom_name="ball",
        transform=trimesh.transformations.translation_matrix([3, 0, 0]),
    )
    scene.export(tmp_path / "two.glb")
    objects = sorted(load_file(tmp_path / "two.glb"), key=lambda o: o.name)
    assert [o.name for o in objects] == ["two/ball", "two/crate"]
    np.testing.assert_allclose(objects[0].vertices.mean(0), [3, 0, 0], atol=1e-6)  # node transform


def test_mitsuba_xml_meshes_are_imported_with_their_transform(tmp_path, mi):
    import trimesh

    from dsgen.scene.meshes import load_file

    trimesh.creation.box((2, 2, 2)).export(tmp_path / "cube.ply")
    (tmp_path / "scene.xml").write_text(
        '<scene version="3.0.0">\n'
        '  <shape type="ply" id="cube">\n'
        '    <string name="filename" value="cube.ply"/>\n'
        '    <transform name="to_world"><translate x="5" y="1" z="0"/></transform>\n'
        "  </shape>\n"
        "</scene>\n"
    )
    (obj,) = load_file(tmp_path / "scene.xml")
    assert obj.name == "cube" and len(obj.faces) == 12
    np.testing.assert_allclose(obj.vertices.min(0), [4, 0, -1], atol=1e-6)
    np.testing.assert_allclose(obj.vertices.max(0), [6, 2, 1], atol=1e-6)
    (tmp_path / "bad.xml").write_text("<scene version='3.0.0'><shape type='nope'/></scene>")
    with pytest.raises(SceneError, match="cannot read mesh"):
        load_file(tmp_path / "bad.xml")
