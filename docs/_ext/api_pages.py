"""One page per public name of ``visalign_opt``, written before Sphinx reads the sources.

A module's public names are its ``__all__``, or, without one, the names not starting with
``_`` that the module itself defines (functions, classes, assignments). Packages re-export
names from their modules, so each object is documented once, at its canonical place:

* a class or function: the deepest package that exports it (``visalign_opt.stage.Stage``,
  not ``visalign_opt.Stage`` or ``visalign_opt.stage.kinematics.Stage``), else its module;
* a constant: the module that assigns it, where its ``#:`` comment is.

Every module page lists all of its public names with links to those pages. The pages go to
``docs/_generated/api/`` (not under version control). References by any other name the object
is exported or defined under are resolved to its page.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

PACKAGE = "visalign_opt"
OUT = Path(__file__).resolve().parent.parent / "_generated" / "api"
MAX_VALUE = 60  # a constant whose repr is longer is shown without its value


@dataclass(frozen=True)
class Entry:
    """One documented object: where it is documented, what it is, and its page."""

    module: str  # canonical module (or package) name
    name: str
    kind: str  # autodoc directive suffix: class, exception, function, data
    page: str  # docname, relative to the docs folder
    show_value: bool  # a constant's value is short enough to show

    @property
    def fullname(self) -> str:
        """The dotted name the object is documented under."""
        return f"{self.module}.{self.name}"


def public_modules() -> list[str]:
    """The package and every submodule whose dotted path has no part starting with ``_``."""
    package = importlib.import_module(PACKAGE)
    names = [m.name for m in pkgutil.walk_packages(package.__path__, f"{PACKAGE}.")]
    return [PACKAGE] + sorted(n for n in names
                              if not any(p.startswith("_") for p in n.split(".")))


def public_names(module: ModuleType) -> list[str]:
    """``__all__``, or the public names the module's own source defines."""
    if hasattr(module, "__all__"):
        return list(module.__all__)
    tree = ast.parse(inspect.getsource(module))
    names: list[str] = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.append(node.name)
        elif isinstance(node, ast.Assign):
            names += [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.append(node.target.id)
    return [n for n in dict.fromkeys(names) if not n.startswith("_")]


def kind(obj: Any) -> str:
    """The autodoc directive that documents ``obj``."""
    if isinstance(obj, type):
        return "exception" if issubclass(obj, BaseException) else "class"
    # numba's compiled functions keep the Python one as py_func; lru_cache as __wrapped__
    target = inspect.unwrap(getattr(obj, "py_func", obj))
    return "function" if inspect.isroutine(target) else "data"


def collect() -> tuple[dict[str, list[Entry]], list[Entry]]:
    """The entries of every public module's names, and every entry once."""
    exported: dict[str, list[tuple[str, Any]]] = {}
    exporters: dict[tuple[str, int], list[ModuleType]] = {}
    for modname in public_modules():
        module = importlib.import_module(modname)
        exported[modname] = [(n, getattr(module, n)) for n in public_names(module)]
        for name, obj in exported[modname]:
            exporters.setdefault((name, id(obj)), []).append(module)

    homes = {}
    for (name, ident), modules in exporters.items():
        obj = getattr(modules[0], name)
        packages = [m for m in modules if hasattr(m, "__path__")]
        candidates = packages if kind(obj) != "data" and packages else modules
        homes[name, ident] = max(candidates, key=lambda m: m.__name__.count(".")).__name__
    entries = {}
    seen: set[str] = set()
    for (name, ident), home in sorted(homes.items(), key=lambda item: (item[1], item[0][0])):
        obj = getattr(importlib.import_module(home), name)
        # one folder per module; names differing only in case (Margins, margins) get a
        # "-" (never part of a Python name), so that case-insensitive file systems keep both
        page = f"_generated/api/{home}/{name}"
        while page.lower() in seen:
            page += "-"
        seen.add(page.lower())
        entries[name, ident] = Entry(home, name, kind(obj), page, len(repr(obj)) <= MAX_VALUE)
    listing = {modname: [entries[n, id(obj)] for n, obj in names]
               for modname, names in exported.items()}
    return listing, list(entries.values())


def _title(text: str) -> list[str]:
    return [text, "=" * len(text), ""]


def module_page(modname: str, names: list[Entry], own: list[Entry],
                shadowed: bool) -> str:
    """A module's docstring, a table of its public names, and the pages documented here."""
    lines = _title(modname) + [f".. automodule:: {modname}"]
    if shadowed:  # the package re-exports a function of the same name as this module
        lines.append("   :no-index:")
    lines.append("")
    if names:
        # autosummary wants the current module's own names relative to it
        lines += [".. autosummary::", ""]
        lines += [f"   ~{e.fullname.removeprefix(modname + '.')}" for e in names] + [""]
    if own:
        lines += [".. toctree::", "   :hidden:", ""]
        lines += [f"   /{e.page}" for e in own] + [""]
    return "\n".join(lines)


def object_page(entry: Entry) -> str:
    """One object, documented with its members."""
    lines = _title(entry.fullname) + [f".. currentmodule:: {entry.module}", "",
                                      f".. auto{entry.kind}:: {entry.name}"]
    if entry.kind in ("class", "exception"):
        lines += ["   :members:", "   :show-inheritance:"]
    elif entry.kind == "data" and not entry.show_value:
        lines.append("   :no-value:")
    return "\n".join(lines) + "\n"


def write_pages(listing: dict[str, list[Entry]], entries: list[Entry]) -> None:
    """Write the index and every page (only those whose text changed); drop stale pages."""
    fullnames = {e.fullname for e in entries}
    texts = {"index.rst": "\n".join(_title("API reference") + [
        "Every public name, documented once where it is best imported from; each module's",
        "page lists all the names it exports.", "",
        ".. toctree::", "   :maxdepth: 1", ""] + [f"   {m}" for m in listing]) + "\n"}
    for modname, names in listing.items():
        own = [e for e in entries if e.module == modname]
        texts[f"{modname}.rst"] = module_page(modname, names, own, modname in fullnames)
    for e in entries:
        texts[e.page.removeprefix("_generated/api/") + ".rst"] = object_page(e)
    for rel, text in texts.items():
        path = OUT / rel
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
    for path in OUT.rglob("*.rst"):
        if path.relative_to(OUT).as_posix() not in texts:
            path.unlink()


def _drop_type_docstring(app: Any, what: str, name: str, obj: Any, options: Any,
                         lines: list[str]) -> None:
    # a constant without a #: comment would show the docstring of its type (dict, ndarray)
    own = inspect.cleandoc("\n".join(lines))
    if what == "data" and own and own == inspect.cleandoc(getattr(obj, "__doc__", None) or ""):
        lines.clear()


def aliases(listing: dict[str, list[Entry]], entries: list[Entry]) -> dict[str, str]:
    """Every dotted name an object is exported or defined under → where it is documented.

    A bare name maps too when exactly one documented object has it.
    """
    names: dict[str, str] = {}
    for modname, module_entries in listing.items():
        module = importlib.import_module(modname)
        for e in module_entries:
            obj = getattr(module, e.name)
            names[f"{modname}.{e.name}"] = e.fullname
            if isinstance(obj, type) or e.kind == "function":
                names[f"{obj.__module__}.{obj.__qualname__}"] = e.fullname
    bare: dict[str, list[str]] = {}
    for e in entries:
        bare.setdefault(e.name, []).append(e.fullname)
    return {**{n: full[0] for n, full in bare.items() if len(full) == 1}, **names}


_ALIASES: dict[str, str] = {}


def _on_builder_inited(app: Any) -> None:
    listing, entries = collect()
    write_pages(listing, entries)
    _ALIASES.clear()
    _ALIASES.update(aliases(listing, entries))


def _resolve_alias(app: Any, env: Any, node: Any, contnode: Any) -> Any:
    # a reference by the defining module (visalign_opt.loop.results.Cycle), a re-export
    # (visalign_opt.Stage) or a unique bare name (paper_stage), to the documented object;
    # members follow their class (StagePlant.step)
    if node.get("refdomain") != "py":
        return None
    parts = node["reftarget"].split(".")
    module = node.get("py:module")
    for i in range(len(parts), 0, -1):
        head, rest = ".".join(parts[:i]), parts[i:]
        found = (module and _ALIASES.get(f"{module}.{head}")) or _ALIASES.get(head)
        if found:
            return env.get_domain("py").resolve_xref(env, node["refdoc"], app.builder, "obj",
                                                  ".".join([found, *rest]), node, contnode)
    return None


def setup(app: Any) -> dict[str, Any]:
    """Write the pages when the build starts; keep constants' docs their own; resolve aliases."""
    app.connect("builder-inited", _on_builder_inited)
    app.connect("autodoc-process-docstring", _drop_type_docstring, priority=100)
    app.connect("missing-reference", _resolve_alias)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
