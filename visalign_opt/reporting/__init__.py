"""Reporting: Markdown tables and JSON output, figures of alignment runs, the HTML report.

- :mod:`~visalign_opt.reporting.tables`: ``markdown_table``, ``write_json``, ``summary_us``,
  ``time_calls``, ``is_fast`` (light: numpy only);
- :mod:`~visalign_opt.reporting.figures`: ``plot_frames``, ``plot_misalignment``,
  ``plot_joints``, ``plot_joint_errors``, ``plot_internal_force`` (matplotlib on an Agg
  canvas; the global backend is never changed);
- :mod:`~visalign_opt.reporting.html`: ``write_report`` (figures plus ``index.html``).

Names load lazily, so that a table helper does not import matplotlib.
"""

from __future__ import annotations

from .._lazy import lazy_getattr

_LAZY = {
    "is_fast": "tables",
    "machine_info": "tables",
    "markdown_table": "tables",
    "summary_us": "tables",
    "time_calls": "tables",
    "write_json": "tables",
    "plot_frames": "figures",
    "plot_internal_force": "figures",
    "plot_joint_errors": "figures",
    "plot_joints": "figures",
    "plot_misalignment": "figures",
    "plot_sweep": "figures",
    "write_report": "html",
}

__getattr__ = lazy_getattr(__name__, _LAZY)


__all__ = sorted(_LAZY)
