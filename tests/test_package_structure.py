"""Structure of the visalign_opt package: no import cycle, no module over 500 lines.

The import graph is built from the sources with :mod:`ast`. Every import statement counts,
wherever it is (module level, inside a function, under ``if TYPE_CHECKING``), and so do the
lazy maps of :func:`visalign_opt._lazy.lazy_getattr` (a package that loads a submodule on
first use of a name). Importing ``a.b.c`` also runs the ``__init__`` of ``a.b`` and ``a``,
so an import has an edge to each package above its target too, except the packages above the
importer itself (already being loaded when it runs). Not in the graph: imports by computed
name (``importlib.import_module`` of a variable: the CLI's command dispatch and the root
package's ``vision``/``control``/``sim`` attributes, each loading a package below the caller).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import visalign_opt

ROOT = Path(visalign_opt.__file__).parent
PKG = visalign_opt.__name__

#: the longest a module may be [lines]
MAX_LINES = 500
#: generated or data modules exempt from MAX_LINES (none today)
SIZE_EXEMPT: frozenset[str] = frozenset()


def _modules(root: Path, package: str) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` file under ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join((package, *parts))] = path
    return out


def _ancestors(name: str) -> list[str]:
    """The packages above a dotted name, nearest first (``a.b.c`` -> ``a.b``, ``a``)."""
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(len(parts) - 1, 0, -1)]


def _base(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute name ``from <base> import ...`` of ``module`` refers to."""
    if not node.level:
        return node.module or ""
    package = module if is_package else module.rpartition(".")[0]
    for _ in range(node.level - 1):
        package = package.rpartition(".")[0]
    return f"{package}.{node.module}" if node.module else package


def _lazy_targets(tree: ast.Module, module: str) -> set[str]:
    """Submodules a package's ``lazy_getattr(__name__, names)`` map loads on first use."""
    dicts = {t.id: node.value for node in tree.body if isinstance(node, ast.Assign)
             for t in node.targets if isinstance(t, ast.Name) and isinstance(node.value, ast.Dict)}
    out = set()
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "lazy_getattr"
                and len(node.args) == 2):
            names = node.args[1]
            if isinstance(names, ast.Name):
                names = dicts.get(names.id, names)
            if isinstance(names, ast.Dict):
                out.update(f"{module}.{v.value}" for v in names.values
                           if isinstance(v, ast.Constant) and isinstance(v.value, str))
    return out


def import_graph(root: Path, package: str) -> dict[str, set[str]]:
    """Module -> the package's modules that importing it (or calling into it) loads."""
    modules = _modules(root, package)
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_package = path.name == "__init__.py"
        targets = _lazy_targets(tree, module)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = _base(module, is_package, node)
                targets.add(base)
                # ``from pkg import sub`` loads the submodule; ``from pkg import name`` the package
                targets.update(f"{base}.{a.name}" for a in node.names)
        own = set(_ancestors(module)) | {module}
        for target in targets:
            for name in (target, *_ancestors(target)):
                if name in modules and name not in own:
                    graph[module].add(name)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a path that returns to its start, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text, encoding="utf-8")
    return root


def test_scan_finds_a_cycle_closed_inside_a_function(tmp_path):
    """A cycle whose way back is an import inside a function is found (the old metrics one)."""
    root = _write(tmp_path / "pkg", {
        "__init__.py": "",
        "metrics.py": "from .scenarios import Setup\n",
        "scenarios.py": "class Setup:\n    pass\n\n\ndef run():\n    from .metrics import m\n",
    })
    assert find_cycle(import_graph(root, "pkg")) == ["pkg.metrics", "pkg.scenarios",
                                                     "pkg.metrics"]


def test_scan_finds_a_cycle_through_a_package_init(tmp_path):
    """Importing a submodule runs its package's ``__init__``: a cycle through it is found."""
    root = _write(tmp_path / "pkg", {
        "__init__.py": "",
        "metrics.py": "from .rooms.low import Setup\n",
        "rooms/__init__.py": "from .high import run\n",
        "rooms/low.py": "class Setup:\n    pass\n",
        "rooms/high.py": "from ..metrics import m\n",
    })
    cycle = find_cycle(import_graph(root, "pkg"))
    assert cycle is not None and set(cycle) == {"pkg.metrics", "pkg.rooms", "pkg.rooms.high"}


def test_scan_finds_a_cycle_through_a_lazy_map(tmp_path):
    """A package's lazy map is an edge: a submodule importing the package back is a cycle."""
    root = _write(tmp_path / "pkg", {
        "__init__.py": "",
        "_lazy.py": "def lazy_getattr(package, names):\n    pass\n",
        "sub/__init__.py": ("from .._lazy import lazy_getattr\n\n"
                            "_LAZY = {'thing': 'heavy'}\n"
                            "__getattr__ = lazy_getattr(__name__, _LAZY)\n"),
        "sub/heavy.py": "from ..other import x\n",
        "other.py": "from .sub import thing\n",
    })
    cycle = find_cycle(import_graph(root, "pkg"))
    assert cycle is not None and set(cycle) == {"pkg.other", "pkg.sub", "pkg.sub.heavy"}


def test_scan_sees_the_package():
    """The scan finds the package's modules and known edges (so the checks below can fail)."""
    graph = import_graph(ROOT, PKG)
    assert len(graph) > 100
    # a module-level edge, a function-level edge, and the package __init__ a submodule loads
    assert f"{PKG}.metrics" in graph[f"{PKG}.setup.runs"]
    assert f"{PKG}.sim.scene" in graph[f"{PKG}.setup.build"]
    assert f"{PKG}.setup" in graph[f"{PKG}.metrics"]
    # a lazy map: the vision package loads its detector module on first use
    assert f"{PKG}.vision.detect" in graph[f"{PKG}.vision"]


def test_no_import_cycle_in_the_package():
    """No import cycle among visalign_opt's modules (all imports, wherever they are)."""
    assert find_cycle(import_graph(ROOT, PKG)) is None


def test_metrics_sit_below_the_runs_and_above_the_set_up():
    """``metrics`` imports the set-up it reads, never the runs that call it."""
    graph = import_graph(ROOT, PKG)
    assert graph[f"{PKG}.setup"] == set()  # loading one room loads none above it
    assert not {f"{PKG}.setup.runs", f"{PKG}.scenarios"} & graph[f"{PKG}.metrics"]
    assert not {f"{PKG}.metrics", f"{PKG}.setup.runs"} & (
        graph[f"{PKG}.setup.build"] | graph[f"{PKG}.setup.recipes"]
        | graph[f"{PKG}.setup.scenario"] | graph[f"{PKG}.setup.tuning"])


def _line_counts() -> dict[str, int]:
    return {name: len(path.read_text(encoding="utf-8").splitlines())
            for name, path in _modules(ROOT, PKG).items()}


def test_line_count_sees_the_modules():
    """The count covers the package (including subpackages) and counts lines as wc does."""
    counts = _line_counts()
    path = ROOT / "control" / "allocation" / "allocator.py"
    assert counts[f"{PKG}.control.allocation.allocator"] == path.read_bytes().count(b"\n")
    assert SIZE_EXEMPT <= set(counts)


def test_no_module_over_500_lines():
    """Every module is at most 500 lines (generated or data modules excepted: none today)."""
    too_long = {name: n for name, n in _line_counts().items()
                if n > MAX_LINES and name not in SIZE_EXEMPT}
    assert too_long == {}


# -- the set-up layer's public names and each room's standalone import -------------------------
#: every name imported from ``visalign_opt.scenarios`` anywhere in the project
SCENARIOS_NAMES = (
    "CONTROLLERS", "FIG14_PHI", "FOV_MARGIN", "HALF_FOV", "STANDARD_SCENARIOS", "TUNING",
    "ControllerRecipe", "LoopTuning", "Scenario", "Setup", "align_setup", "build_setup",
    "commission", "compare_controllers", "make_controller", "make_plan", "marks_in_view",
    "plant_params", "random_scenarios", "recipe", "run_scenario", "scene_cameras", "sweep_task")


def test_scenarios_keeps_its_names():
    """``visalign_opt.scenarios`` exports every name it had, each the room's own object."""
    import importlib

    from visalign_opt import scenarios

    for name in SCENARIOS_NAMES:
        obj = getattr(scenarios, name)
        home = getattr(obj, "__module__", None)
        if isinstance(home, str) and home.startswith(f"{PKG}.setup."):
            assert getattr(importlib.import_module(home), name) is obj, name
    assert set(scenarios.__all__) <= set(SCENARIOS_NAMES)


STANDALONE_IMPORT = """
import importlib, sys, traceback
failed = {}
for name in sys.argv[1:]:
    for loaded in [m for m in sys.modules if m.split(".")[0] == "visalign_opt"]:
        del sys.modules[loaded]
    try:
        importlib.import_module(name)
    except Exception:
        failed[name] = traceback.format_exc().strip().splitlines()[-1]
print(failed)
"""


@pytest.mark.parametrize("group", [
    ("metrics", "scenarios", "setup", "setup.tuning", "setup.scenario", "setup.recipes",
     "setup.build", "setup.runs", "worlds", "station.request"),
    ("control.allocation._kernels", "control.allocation._safe_kernel",
     "control.allocation._qpdata", "control.allocation._recovery",
     "control.allocation.allocator", "control.servo.tunings", "control.servo.design",
     "vision._coverage", "vision.render"),
])
def test_each_split_module_imports_first(group):
    """Each module of the split imports with no other visalign_opt module loaded before it.

    One fresh interpreter per group; the package's modules are dropped from ``sys.modules``
    before each import (numpy, numba and OpenCV stay loaded: they cannot hide a cycle).
    """
    names = [f"{PKG}.{g}" for g in group]
    out = subprocess.run([sys.executable, "-c", STANDALONE_IMPORT, *names], capture_output=True,
                         text=True, timeout=300, check=True)
    assert out.stdout.strip() == "{}", out.stdout
