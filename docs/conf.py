"""Sphinx configuration: the API from the docstrings, the maths, the CLI and the benchmarks.

Builds offline (no intersphinx). ``python -m sphinx -W -b html docs docs/_build/html``.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE / "_ext"), str(HERE.parent)]

from visalign_opt import __version__  # noqa: E402

project = "visalign_opt"
author = "visalign_opt developers"
copyright = "visalign_opt developers"
release = version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_parser",
    "api_pages",
    "cli_help",
    "benchmark_tables",
]

exclude_patterns = ["_build"]
templates_path: list[str] = []
html_theme = "alabaster"
html_static_path: list[str] = []

autosummary_generate = False  # the pages come from api_pages
autodoc_member_order = "bysource"
autodoc_typehints = "description"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
