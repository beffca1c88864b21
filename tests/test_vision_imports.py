"""Import structure of visalign_opt.vision: each module imports alone, and there is no cycle."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from test_package_structure import STANDALONE_IMPORT, find_cycle

import visalign_opt.vision as vision

PKG = vision.__name__
ROOT = Path(vision.__file__).parent


def _name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join((PKG, *parts))


MODULES = {_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> list[str]:
    """The vision modules an import statement of ``module`` loads."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        if node.level:
            package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
            for _ in range(node.level - 1):
                package = package.rpartition(".")[0]
            base = f"{package}.{node.module}" if node.module else package
        else:
            base = node.module or ""
        # ``from pkg import sub`` loads the submodule; ``from pkg import name`` the package
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                 for a in node.names]
    return [n for n in names if n in MODULES]


def _scan() -> tuple[dict[str, set[str]], list[str]]:
    """Module-level import graph among vision modules, and the imports made in functions."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    in_functions: list[str] = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Import | ast.ImportFrom) and _targets(module, node):
                    in_functions.append(f"{module}:{node.lineno}")
                elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute | ast.Name)
                      and getattr(node.func, "attr", getattr(node.func, "id", None))
                      in ("import_module", "__import__")):
                    in_functions.append(f"{module}:{node.lineno} (dynamic)")
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                graph[module].update(t for t in _targets(module, node) if t != module)
    return graph, in_functions


def test_scan_sees_the_vision_modules():
    """The scan finds the subpackage's modules and their imports (so the checks can fail)."""
    graph, _ = _scan()
    assert f"{PKG}.detect" in MODULES and f"{PKG}.methods.paper" in MODULES
    assert f"{PKG}.methods" in graph[f"{PKG}.detect"]
    assert f"{PKG}.result" in graph[f"{PKG}.methods.paper"]
    assert find_cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]


def test_no_vision_import_inside_a_function():
    """No vision module imports another vision module inside a function body."""
    assert _scan()[1] == []


def test_vision_import_graph_is_acyclic():
    """The module-level imports among the vision modules form no cycle."""
    assert find_cycle(_scan()[0]) is None


def test_each_vision_module_imports_standalone():
    """Every vision module imports first, with no other visalign_opt module loaded.

    One fresh interpreter for all modules, the package's modules dropped from ``sys.modules``
    before each import (numpy, OpenCV and numba stay loaded: they cannot hide a cycle).
    """
    out = subprocess.run([sys.executable, "-c", STANDALONE_IMPORT, *MODULES], capture_output=True,
                         text=True, timeout=120, check=True)
    assert out.stdout.strip() == "{}", out.stdout


def test_public_names_resolve():
    """Every name the subpackage exports resolves, and the detect module keeps its names."""
    from visalign_opt.vision import detect

    for name in vision.__all__:
        assert getattr(vision, name) is not None, name
    for name in ("detect_marks", "MarkDetector", "MarkDetection", "METHODS", "STATUSES"):
        assert getattr(detect, name) is getattr(vision, name), name
