"""The demo report: PNG figures of alignment runs and an ``index.html`` that shows them."""

from __future__ import annotations

import html
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from .._validate import output_path, write_text
from ..exceptions import InputError, ParameterError
from .figures import (
    check_results,
    check_title,
    plot_frames,
    plot_internal_force,
    plot_joints,
    plot_misalignment,
)

if TYPE_CHECKING:
    from ..loop import AlignmentResult


def write_report(results: Mapping[str, AlignmentResult], out_dir: str | Path, *,
                 title: str = "visalign demo") -> Path:
    """Write figures and ``index.html`` for ``results`` (label → result) into ``out_dir``.

    The first entry is the main run: its camera frames and joint traces are drawn.
    Returns the path of ``index.html``.

    Raises:
        InputError: ``out_dir`` cannot be a folder written to (checked first).
        ParameterError: ``results`` is not a non-empty mapping of label to result.
    """
    out = output_path(out_dir, "out_dir", kind="dir")
    if not isinstance(results, Mapping) or not results:
        raise ParameterError("results must be a non-empty mapping of label -> "
                             "AlignmentResult", name="results")
    check_results(results)
    check_title(title)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"out_dir: cannot create {out}: {err.strerror or err}",
                         name="out_dir") from err
    figures: list[tuple[str, Path]] = []
    main_label, main = next(iter(results.items()))
    figures.append((f"Camera frames, first and last look ({main_label})",
                    plot_frames(main, out / "frames.png")))
    figures.append(("True misalignment per look", plot_misalignment(results,
                                                                    out / "misalignment.png")))
    for i, (label, res) in enumerate(results.items()):
        figures.append((f"Joint references, readings and errors ({label})",
                        plot_joints(res, out / f"joints_{i}.png", title=label)))
    figures.append(("Internal force", plot_internal_force(results, out / "internal_force.png")))

    rows = []
    for label, res in results.items():
        tact = res.tact
        f = res.final_true
        true = ("<td>—</td>" * 3 if f is None else
                f"<td>{f.x * 1e6:.3f}</td><td>{f.y * 1e6:.3f}</td><td>{f.phi * 1e6:.2f}</td>")
        rows.append(
            f"<tr><td>{html.escape(label)}</td><td>{'yes' if res.success else 'no'}</td>"
            f"<td>{res.n_moves}</td><td>{tact['total'] * 1e3:.1f}</td>{true}</tr>")
    reports = "".join(f"<h3>{html.escape(label)}</h3><pre>{html.escape(res.report())}</pre>"
                      for label, res in results.items())
    imgs = "".join(f"<figure><img src='{p.name}' alt='{html.escape(cap)}'>"
                   f"<figcaption>{html.escape(cap)}</figcaption></figure>" for cap, p in figures)
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}
img{{max-width:100%}}figure{{margin:1.5em 0}}pre{{background:#f6f6f6;padding:8px}}</style>
</head><body><h1>{html.escape(title)}</h1>
<table><tr><th>run</th><th>aligned</th><th>moves</th><th>tact [ms]</th>
<th>final dx [µm]</th><th>final dy [µm]</th><th>final dφ [µrad]</th></tr>
{''.join(rows)}</table>
{reports}
{imgs}
</body></html>
"""
    index = out / "index.html"
    write_text(index, page, "out_dir")
    return index


__all__ = ["write_report"]
