"""The package's layers import one way: the import graph of src/dsgen, read from the source (every
import, function-level ones included), has no cycle, and no module imports a layer above its own."""

from __future__ import annotations

import ast
from pathlib import Path

import dsgen

ROOT = Path(dsgen.__file__).parent

LAYERS = [
    (
        "dsgen.schema",
        "dsgen.camera",
        "dsgen.backend",
        "dsgen.seeds",
        "dsgen.progress",
        "dsgen.stopping",
        "dsgen.threads",
        "dsgen.heap",
        "dsgen.builtin",
        "dsgen.defaults",
    ),
    ("dsgen.scene", "dsgen.storage"),
    (
        "dsgen.render.geometry",
        "dsgen.render.materials",
        "dsgen.render.film",
        "dsgen.render.sampler",
        "dsgen.render.shading",
        "dsgen.render.attributes",
        "dsgen.render.environment",
        "dsgen.render.jit",
        "dsgen.render.sensor",
        "dsgen.render.integrators",
        "dsgen.render.bsdf",
        "dsgen.render.mitsuba_scene",
        "dsgen.render.plugins",
        "dsgen.render.estimate",
    ),
    ("dsgen.effects",),
    ("dsgen.sample", "dsgen.views", "dsgen.augment"),
    ("dsgen.pipeline",),
    ("dsgen.datasets", "dsgen.learn"),
    ("dsgen.assess",),
]
"""The layers, bottom first (the package's own `dsgen/__init__.py`, its version, is at the
bottom): data-set tools and training above the render pipeline, assessment (baselines,
evaluation, timing, report) above them; every other module (cli, entry) sits on top."""


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports() -> dict[str, set[str]]:
    """Module -> the dsgen modules it imports anywhere in its source."""
    modules = {module_name(p): p for p in ROOT.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, *([node.module] if node.module else [])])
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                           for a in node.names]  # fmt: skip
            found |= {t for t in targets if t in modules and t != name}
        graph[name] = found
    return graph


def layer(name: str) -> int:
    if name == "dsgen":
        return 0
    for i, members in enumerate(LAYERS):
        if any(name == m or name.startswith(m + ".") for m in members):
            return i
    return len(LAYERS)


def test_the_import_graph_has_no_cycle():
    graph = imports()
    state: dict[str, int] = {}

    def visit(n: str, path: list[str]) -> None:
        state[n] = 1
        for m in sorted(graph[n]):
            assert state.get(m) != 1, " -> ".join([*path, m])
            if m not in state:
                visit(m, [*path, m])
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])


def test_no_module_imports_a_layer_above_its_own():
    upward = sorted(
        f"{a} -> {b}" for a, targets in imports().items() for b in targets if layer(b) > layer(a)
    )
    assert upward == []


def test_the_rooms_keep_to_themselves():
    """datasets/ and learn/ import nothing of assess/ nor of each other, render/ no effect, and
    only the entry point imports the command line."""
    graph = imports()
    crossing = sorted(
        f"{a} -> {b}"
        for a, targets in graph.items()
        for b in targets
        if (a.startswith(("dsgen.datasets", "dsgen.learn")) and b.startswith("dsgen.assess"))
        or (a.startswith("dsgen.datasets") and b.startswith("dsgen.learn"))
        or (a.startswith("dsgen.learn") and b.startswith("dsgen.datasets"))
        or (a.startswith("dsgen.render") and b.startswith("dsgen.effects"))
    )
    assert crossing == []
    assert {a for a, t in graph.items() if "dsgen.cli" in t} == {"dsgen.entry"}


def test_the_graph_sees_function_level_imports():
    """The reader itself: the effect's function-level import of its integrator is an edge, and
    the command line is at the top, imported by nobody."""
    graph = imports()
    assert "dsgen.render.integrators.ao" in graph["dsgen.effects.ao"]
    assert [a for a, targets in graph.items() if "dsgen.cli" in targets] == ["dsgen.entry"]


def test_only_the_renderer_imports_mitsuba_and_drjit_at_module_level():
    """What the README's Layout says: module-level imports of mitsuba or drjit are in render/
    alone; everything else (effects, backend, mesh import) imports them inside functions."""
    found = []
    for path in ROOT.rglob("*.py"):
        for node in ast.parse(path.read_text()).body:
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            if any(n.split(".")[0] in ("mitsuba", "drjit") for n in names):
                found.append(module_name(path))
    assert found and all(m.startswith("dsgen.render.") for m in found), sorted(set(found))


def test_the_command_line_imports_nothing_heavy():
    """The configs the CLI is built from are imported, from light modules: `dsgen -h` loads no
    torch, numpy, trimesh or mitsuba."""
    import subprocess
    import sys

    code = "import sys, dsgen.cli; print(' '.join(m for m in HEAVY if m in sys.modules))"
    heavy = "HEAVY = ('torch', 'numpy', 'trimesh', 'mitsuba', 'drjit'); "
    out = subprocess.run([sys.executable, "-c", heavy + code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "", out.stdout + out.stderr
