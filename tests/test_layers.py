"""The layers only point down: gv (format, device, parameters) <- gv.tools (baking) and
gv <- gv.runtime (cache, renderer) <- gv.pipelines (the user-facing API, scenes, the sweep).

Every import statement of every module is read, those inside functions too (a lazy import
is still a dependency), so moving a module up or down cannot hide one."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# folder -> the gv sub-packages its modules must not import
FORBIDDEN = {
    "gv": ("gv.tools", "gv.runtime", "gv.pipelines"),
    "tools": ("gv.runtime", "gv.pipelines"),
    "runtime": ("gv.tools", "gv.pipelines"),
}
# The one module of gv/ that sits on top of everything: gv.testing, the pytest plugin (its
# fixture renders through gv.pipelines); it lives in gv/ so that its entry point is `gv.testing`.
EXCEPTIONS = {"gv/testing.py"}


def imported_modules(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            # `from gv import tools` names the sub-package in the alias
            if node.module == "gv":
                found += [(node.lineno, f"gv.{alias.name}") for alias in node.names]
    return found


def violations(folder: str) -> list[str]:
    bad = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        if path.relative_to(ROOT).as_posix() in EXCEPTIONS:
            continue
        for line, module in imported_modules(path):
            for banned in FORBIDDEN[folder]:
                if module == banned or module.startswith(banned + "."):
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    return bad


@pytest.mark.parametrize("folder", sorted(FORBIDDEN))
def test_layer_imports_only_what_lies_below(folder: str) -> None:
    assert violations(folder) == []


def test_the_check_sees_lazy_imports(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from gv.pipelines.scene import load_scene\n    from gv import tools\n")
    assert [name for _, name in imported_modules(module)] == ["gv.pipelines.scene", "gv", "gv.tools"]
