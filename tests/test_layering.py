"""The layering rule of docs/design/architecture.md, read from the source with ``ast``.

identification/ and control/ never import hubo_arm, nor each other; inside hubo_arm the
library (robot, profile, stages, pipeline, report, ...) never imports the CLI, and the stages
never import the pipeline or the report. identification/ is a stack of subpackages
(``IDENTIFICATION_LAYERS``, lowest first): a module imports its own subpackage or lower
ones. No module of the three packages is part of an import circle (every import counts,
those inside functions and under ``TYPE_CHECKING`` too).

Every checker takes the root folder it reads (the checkout by default), so the negative tests
plant their probe modules in a small fake package tree under ``tmp_path`` and never write into
the source tree.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imports_of(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """(line, module) of every import in a file under ``root``, relative imports made
    absolute."""
    return list(_scan(path.read_text(encoding="utf-8"), str(path), str(root))[0])


@functools.cache
def _scan(text: str, filename: str, root: str
          ) -> tuple[tuple[tuple[int, str], ...], tuple[str, ...]]:
    """A file's imports (as ``imports_of``) and the ``a.b`` of each absolute ``from a import
    b``, by the file's text (so a changed or planted file is read again)."""
    tree = ast.parse(text, filename=filename)
    package = ".".join(Path(filename).relative_to(root).with_suffix("").parts[:-1])
    found = []
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, module]) if module else ".".join(base)
            found.append((node.lineno, module))
            if node.module and not node.level:
                names += [f"{node.module}.{alias.name}" for alias in node.names]
    return tuple(found), tuple(names)


# identification's subpackages, lowest first (docs/design/architecture.md)
IDENTIFICATION_LAYERS = (
    "io", "compute", "signal", "regressor", "estimation", "logs", "streaming", "physical",
    "trajectories", "excitation", "urdf", "payload",
)
MAX_MODULES_PER_FOLDER = 12


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def sources(folder: str, root: Path = ROOT) -> list[Path]:
    return sorted((root / folder).rglob("*.py"))


def violations(folder: str, forbidden: tuple[str, ...], root: Path = ROOT) -> list[str]:
    """``file:line imports module`` for each import of a ``forbidden`` package (or one of its
    submodules) by a module of ``root/folder``."""
    out = []
    for path in sources(folder, root):
        for line, module in imports_of(path, root):
            if any(module == f or module.startswith(f + ".") for f in forbidden):
                out.append(f"{path.relative_to(root).as_posix()}:{line} imports {module}")
    return out


@pytest.mark.parametrize("folder, forbidden", [
    ("identification", ("hubo_arm", "control", "tests", "scripts")),
    ("control", ("hubo_arm", "identification", "tests", "scripts")),
])
def test_robot_agnostic_packages_import_neither_hubo_arm_nor_each_other(folder, forbidden):
    assert sources(folder), folder
    assert violations(folder, forbidden) == []


def test_hubo_arm_library_never_imports_its_cli_or_tests():
    bad = []
    for path in sources("hubo_arm"):
        rel = path.relative_to(ROOT)
        if rel.parts[1] == "cli" or rel.name == "__main__.py":
            continue
        for line, module in imports_of(path):
            if module.startswith(("hubo_arm.cli", "tests", "scripts")):
                bad.append(f"{rel}:{line} imports {module}")
    assert bad == []


def test_stages_import_neither_pipeline_nor_report():
    assert violations("hubo_arm/stages", ("hubo_arm.pipeline", "hubo_arm.report")) == []


def test_layout_and_report_do_not_import_the_pipeline():
    for name in ("layout.py", "report.py"):
        mods = [m for _, m in imports_of(ROOT / "hubo_arm" / name)]
        assert "hubo_arm.pipeline" not in mods, name


def fake_tree(root: Path, files: dict[str, str]) -> Path:
    """A package tree under ``root``: each ``relative/path.py`` with its text, and an
    ``__init__.py`` in every folder on the way. Returns ``root``."""
    for rel, text in files.items():
        path = root / rel
        for folder in path.relative_to(root).parents:
            if folder != Path("."):
                (root / folder).mkdir(parents=True, exist_ok=True)
                init = root / folder / "__init__.py"
                if not init.exists():
                    init.write_text('"""A probe package."""\n')
        path.write_text(text)
    return root


def test_the_checker_sees_a_violation(tmp_path):
    """The rule can fail: an upward import in a file is found (and a clean tree passes)."""
    root = fake_tree(tmp_path, {"identification/io/clean.py": "import numpy\n"})
    assert violations("identification", ("hubo_arm",), root) == []
    fake_tree(root, {"identification/_layering_probe.py":
                     "from hubo_arm.robot import load_robot\n"})
    assert violations("identification", ("hubo_arm",), root) == [
        "identification/_layering_probe.py:1 imports hubo_arm.robot"]


def layer_violations(root: Path = ROOT) -> list[str]:
    """Imports of identification's modules (under ``root``) that reach a higher
    subpackage."""
    out = []
    for path in sources("identification", root):
        parts = path.relative_to(root / "identification").parts
        if len(parts) == 1:
            continue
        own = IDENTIFICATION_LAYERS.index(parts[0])
        for line, module in imports_of(path, root):
            names = module.split(".")
            if names[0] != "identification" or len(names) < 2 or names[1] == "errors":
                continue
            if IDENTIFICATION_LAYERS.index(names[1]) > own:
                out.append(f"{path.relative_to(root).as_posix()}:{line} imports {module}")
    return out


def import_graph(folders: tuple[str, ...] = ("identification", "hubo_arm", "control"),
                 root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the modules of ``root/folders`` it imports (``from a import b`` counts a.b
    when b is a module)."""
    paths = [p for folder in folders for p in sources(folder, root)]
    modules = {module_name(p, root) for p in paths}
    graph: dict[str, set[str]] = {}
    for path in paths:
        name = module_name(path, root)
        deps = set()
        found, names = _scan(path.read_text(encoding="utf-8"), str(path), str(root))
        deps.update(module for _, module in found)
        deps.update(names)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def import_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_identification_is_its_subpackages_only():
    """Besides the subpackages, only ``errors`` (the base of every layer: it imports nothing
    of the project)."""
    loose = sorted(p.name for p in (ROOT / "identification").glob("*.py"))
    assert loose == ["__init__.py", "errors.py"]
    assert [m for _, m in imports_of(ROOT / "identification" / "errors.py")
            if m.startswith(("identification", "hubo_arm", "control"))] == []
    folders = sorted(p.name for p in (ROOT / "identification").iterdir()
                     if p.is_dir() and (p / "__init__.py").exists())
    assert folders == sorted(IDENTIFICATION_LAYERS)


@pytest.mark.parametrize("folder", ["identification", "hubo_arm", "control"])
def test_every_package_says_what_it_owns(folder):
    for init in (ROOT / folder).rglob("__init__.py"):
        assert ast.get_docstring(ast.parse(init.read_text())), init.relative_to(ROOT)


@pytest.mark.parametrize("layer", IDENTIFICATION_LAYERS)
def test_identification_subpackages_are_small(layer):
    modules = [p for p in (ROOT / "identification" / layer).glob("*.py")
               if p.name != "__init__.py"]
    assert 1 <= len(modules) <= MAX_MODULES_PER_FOLDER


def test_identification_subpackages_import_only_their_own_layer_or_lower():
    assert layer_violations() == []


def test_no_import_circles():
    assert import_circles(import_graph()) == []


def test_the_checkers_see_a_planted_circle_and_an_upward_import(tmp_path):
    """Both rules can fail: a circle of two probe modules and an upward import are found in a
    fake tree (whose downward-only version passes both)."""
    root = fake_tree(tmp_path, {
        "identification/excitation/pso.py": "from identification.io import atomic\n"
                                            "class SwarmState:\n    pass\n",
        "identification/io/atomic.py": "import os\n",
        "identification/io/_probe_a.py": "from identification.io import _probe_b\n",
        "identification/io/_probe_b.py": "import numpy\n",
    })
    assert import_circles(import_graph(("identification",), root)) == []
    assert layer_violations(root) == []
    fake_tree(root, {"identification/io/_probe_b.py":
                     "def f():\n    from identification.io._probe_a import g\n"
                     "    from identification.excitation.pso import SwarmState\n"})
    assert ["identification.io._probe_a", "identification.io._probe_b"] in \
        import_circles(import_graph(("identification",), root))
    assert layer_violations(root) == [
        "identification/io/_probe_b.py:3 imports identification.excitation.pso"]
