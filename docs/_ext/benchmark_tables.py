"""``.. benchmark-tables:: FOLDER``: the latest results of every benchmark and experiment.

One section per ``FOLDER/*.json`` (relative to the docs folder): its Markdown report when a
``.md`` of the same name exists, then the figures it holds — top-level numbers, strings and
short lists as one table, small tables (a dict of numbers, a dict of rows, a list of rows) as
their own. Bigger or deeper fields are named, not shown. A new result file appears without
editing the docs.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

MAX_ROWS = 30  # a longer table is named, not shown
MAX_LIST = 8  # a list of at most this many numbers or strings is shown as one value


def _scalar(value: Any) -> bool:
    return value is None or isinstance(value, (str, int, float, bool))


def _short(value: Any) -> bool:
    return _scalar(value) or (isinstance(value, list) and len(value) <= MAX_LIST
                              and all(_scalar(v) for v in value))


def cell(value: Any) -> str:
    """A number to four significant digits, a short list joined, anything else as text."""
    if isinstance(value, list):
        return ", ".join(cell(v) for v in value)
    if isinstance(value, float):
        return f"{value:.4g}"
    return "" if value is None else str(value)


def tables(results: dict[str, Any]) -> tuple[list[tuple[str, list[str], list[list[str]]]],
                                              list[str]]:
    """``(caption, header, rows)`` of each table ``results`` holds, and the fields not shown."""
    headline = [[key, cell(v)] for key, v in results.items() if _short(v)]
    found = [("figures", ["field", "value"], headline)] if headline else []
    skipped = []
    for key, value in results.items():
        if _short(value):
            continue
        rows: list[dict[str, Any]] | None = None
        if isinstance(value, dict) and all(_short(v) for v in value.values()):
            found.append((key, ["field", "value"], [[k, cell(v)] for k, v in value.items()]))
            continue
        if isinstance(value, dict) and all(isinstance(v, dict) for v in value.values()):
            rows = [{"": k, **v} for k, v in value.items()]
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            rows = value
        if rows and len(rows) <= MAX_ROWS and all(_short(v) for r in rows for v in r.values()):
            header = list(dict.fromkeys(k for r in rows for k in r))
            found.append((key, header, [[cell(r.get(k)) for k in header] for r in rows]))
        else:
            skipped.append(key)
    return found, skipped


def _table(caption: str, header: list[str], rows: list[list[str]]) -> nodes.table:
    table = nodes.table()
    table += nodes.title(text=caption)
    group = nodes.tgroup(cols=len(header))
    table += group
    group += [nodes.colspec(colwidth=1) for _ in header]
    group += nodes.thead("", _row(header))
    group += nodes.tbody("", *(_row(r) for r in rows))
    return table


def _row(cells: list[str]) -> nodes.row:
    return nodes.row("", *(nodes.entry("", nodes.paragraph(text=c)) for c in cells))


class BenchmarkTables(SphinxDirective):
    """One section per result file."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        """Read every JSON file of the folder and render its report and tables."""
        folder = (Path(self.env.srcdir) / self.arguments[0]).resolve()
        sections = []
        for path in sorted(folder.glob("*.json")):
            self.env.note_dependency(str(path))
            section = nodes.section(ids=[nodes.make_id(f"results-{path.stem}")])
            section += nodes.title(text=path.name)
            report = path.with_suffix(".md")
            if report.exists():
                self.env.note_dependency(str(report))
                # include paths are relative to the document ("/..." to the docs folder)
                here = Path(self.env.doc2path(self.env.docname)).parent
                section += self.parse_text_to_nodes(f".. include:: {os.path.relpath(report, here)}"
                                                    "\n   :parser: myst_parser.sphinx_\n")
            found, skipped = tables(json.loads(path.read_text(encoding="utf-8")))
            section += [_table(*t) for t in found]
            if skipped:
                section += nodes.paragraph(text="Not shown here (see the file): "
                                                + ", ".join(skipped) + ".")
            sections.append(section)
        return sections


def setup(app: Any) -> dict[str, Any]:
    """Register the directive."""
    app.add_directive("benchmark-tables", BenchmarkTables)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
