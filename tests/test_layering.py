"""The layering rule of docs/design/architecture.md, read from the source with ``ast``.

identification/ and control/ never import hubo_arm, nor each other; inside hubo_arm the
library (robot, profile, stages, pipeline, report, ...) never imports the CLI, and the stages
never import the pipeline or the report.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in a file, relative imports made absolute."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, module]) if module else ".".join(base)
            found.append((node.lineno, module))
    return found


def sources(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


def violations(folder: str, forbidden: tuple[str, ...]) -> list[str]:
    out = []
    for path in sources(folder):
        for line, module in imports_of(path):
            if any(module == f or module.startswith(f + ".") for f in forbidden):
                out.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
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


def test_the_checker_sees_a_violation(tmp_path):
    """The rule can fail: an upward import in a file is found."""
    bad = ROOT / "identification" / "_layering_probe.py"
    bad.write_text("from hubo_arm.robot import load_robot\n")
    try:
        assert violations("identification", ("hubo_arm",)) == [
            "identification/_layering_probe.py:1 imports hubo_arm.robot"]
    finally:
        bad.unlink()
