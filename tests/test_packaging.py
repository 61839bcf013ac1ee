"""The distribution as a user installs it: the sdist and the wheel built from it carry the
built-in scenes and maps, and the installed command renders from a folder outside the checkout;
the metadata names a license, the typing marker and the project's links."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

from dsgen.scene.recipe import builtin_recipes
from dsgen.storage import manifest

pytestmark = pytest.mark.heavy  # builds an sdist and a wheel, installs the wheel into a fresh venv

ROOT = Path(__file__).resolve().parents[1]


def _run(*cmd, cwd=None) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=cwd, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return r


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> dict[str, Path]:
    """An sdist of the checkout, and the wheel built from that sdist (not from the tree)."""
    out = tmp_path_factory.mktemp("dist")
    pip = [sys.executable, "-m", "pip"]
    sdist = out / "sdist"
    _run(sys.executable, "-c", "from setuptools import build_meta as b; import sys; "
         f"print(b.build_sdist({str(sdist)!r}))", cwd=ROOT)  # fmt: skip
    (tar,) = sdist.glob("*.tar.gz")
    _run(*pip, "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", out / "wheel", tar)
    (wheel,) = (out / "wheel").glob("*.whl")
    return {"sdist": tar, "wheel": wheel}


def test_sdist_and_wheel_carry_every_scene_and_map(dist):
    scenes = sorted(p.relative_to(ROOT / "scenes") for p in (ROOT / "scenes").rglob("*.*"))
    maps = sorted(p.name for p in (ROOT / "textures/env").iterdir())
    with tarfile.open(dist["sdist"]) as tar:
        names = tar.getnames()
    for rel in scenes:
        assert any(n.endswith(f"/scenes/{rel}") for n in names), rel
    names = zipfile.ZipFile(dist["wheel"]).namelist()
    assert sorted(Path(n).relative_to("dsgen/_scenes") for n in names
                  if n.startswith("dsgen/_scenes/")) == scenes  # fmt: skip
    assert sorted(Path(n).name for n in names if n.startswith("dsgen/_textures/env/")) == maps
    assert "dsgen/py.typed" in names
    (meta,) = [n for n in names if n.endswith(".dist-info/METADATA")]
    info = Parser().parsestr(zipfile.ZipFile(dist["wheel"]).read(meta).decode())
    assert info["Name"] == "dsgen-deep-shading" and info["License-Expression"] == "BSD-3-Clause"
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    urls = dict(u.split(", ", 1) for u in info.get_all("Project-URL"))
    assert {"Homepage", "Documentation", "Changelog", "Issues"} <= urls.keys()


def test_the_installed_wheel_renders_from_an_unrelated_folder(dist, tmp_path):
    """A fresh venv holding only the wheel (its dependencies seen through a path entry, not
    installed again); run from a folder with no checkout above it."""
    venv = tmp_path / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", venv)
    site = Path(sysconfig.get_path("purelib", vars={"base": str(venv), "platbase": str(venv)}))
    deps = Path(sysconfig.get_path("purelib"))
    (site / "deps.pth").write_text(f"{deps}\n")  # a path entry: its own .pth files do not run
    py = venv / "bin/python"
    _run(sys.executable, "-m", "pip", "--python", py, "install", "-q", "--no-deps", dist["wheel"])
    found = _run(py, "-c", "import dsgen.builtin as b; print(b.scenes())").stdout.strip()
    assert found.startswith(str(site)) and Path(found).name == "_scenes"
    work = tmp_path / "elsewhere"
    work.mkdir()
    _run(
        venv / "bin/dsgen", "render", "--effect", "ao", "--scenes", "primitives", "--views", "1",
        "--test-views", "0", "--val-fraction", "0", "--res", "16", "--spp", "4", "--out", "ds",
        cwd=work,
    )  # fmt: skip
    meta = manifest.read(work / "ds")
    assert meta.samples["train"] == 1 and meta.scenes["train"] == ["primitives"]
    listed = _run(venv / "bin/dsgen", "scenes", "list", cwd=work).stdout
    assert all(name in listed for name in builtin_recipes())
