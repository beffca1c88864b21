"""The documentation builds with no warning, and every public name has its page."""

from __future__ import annotations

import importlib
import posixpath
import sys
from pathlib import Path

import pytest
from docutils.nodes import make_id
from sphinx.cmd.build import build_main
from sphinx.util.inventory import InventoryFile

from visalign_opt.cli import build_parser

DOCS = Path(__file__).resolve().parent.parent / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
# the docs' own extensions: what "public" means, and the commands the CLI page shows
import api_pages  # noqa: E402
from cli_help import commands  # noqa: E402

OBJECT_TYPES = ("py:class", "py:exception", "py:function", "py:data")

# Sphinx 9's own napoleon still uses the deprecated mapping interface of autodoc's options
pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings(
    "ignore:The mapping interface for autodoc options objects is deprecated")]


@pytest.fixture(scope="module")
def html(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The HTML docs, built once, warnings as errors, outside the source tree."""
    out = tmp_path_factory.mktemp("html")
    status = build_main(["-W", "--keep-going", "-b", "html", "-q", str(DOCS), str(out)])
    assert status == 0, "the docs build warned or failed (the warnings are printed above)"
    return out


def test_docs_build_without_warnings(html: Path) -> None:
    """The build (warnings as errors) succeeds and writes the index and every section."""
    for page in ("index", "maths", "cli", "benchmarks", "_generated/api/index"):
        assert (html / f"{page}.html").is_file(), page


def _documented(html: Path) -> set[tuple[str, int]]:
    # (name, id) of every object the docs describe, imported back from objects.inv
    with open(html / "objects.inv", "rb") as stream:
        inventory = InventoryFile.load(stream, "", posixpath.join)
    found = set()
    for objtype in OBJECT_TYPES:
        for fullname in inventory.get(objtype, {}):
            modname, _, name = fullname.rpartition(".")
            try:
                obj = getattr(importlib.import_module(modname), name)
            except (ImportError, AttributeError):
                continue  # a member (Class.method), not a module attribute
            found.add((name, id(obj)))
    return found


def test_every_public_name_has_a_page(html: Path) -> None:
    """Each name of each public module's ``__all__`` is documented, on a page of its own."""
    documented = _documented(html)
    missing = []
    for modname in api_pages.public_modules():
        module = importlib.import_module(modname)
        assert (html / "_generated" / "api" / f"{modname}.html").is_file(), modname
        missing += [f"{modname}.{name}" for name in api_pages.public_names(module)
                    if (name, id(getattr(module, name))) not in documented]
    assert not missing, f"public names without a page: {missing}"
    for entry in api_pages.collect()[1]:
        page = (html / f"{entry.page}.html").read_text(encoding="utf-8")
        assert f'id="{entry.fullname}"' in page, entry.fullname


def test_cli_page_lists_every_subcommand(html: Path) -> None:
    """The CLI page has a section per subcommand the parser has when the docs are built."""
    text = (html / "cli.html").read_text(encoding="utf-8")
    progs = [p.prog for p in commands(build_parser())]
    assert len(progs) > 1
    for prog in progs:
        assert f"<h2>{prog}" in text, prog


def test_benchmarks_page_has_every_result_file(html: Path) -> None:
    """Every ``results/*.json`` has its section on the benchmarks page."""
    text = (html / "benchmarks.html").read_text(encoding="utf-8")
    files = sorted((DOCS.parent / "results").glob("*.json"))
    assert files
    for path in files:
        assert f'id="{make_id(f"results-{path.stem}")}"' in text, path.name
