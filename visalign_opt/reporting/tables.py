"""Timing, Markdown tables, JSON output and fast mode, shared by the commands and scripts."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def is_fast(argv_fast: bool = False) -> bool:
    """True when asked for a smoke run: ``--fast`` or the environment variable VISALIGN_FAST=1."""
    return argv_fast or os.environ.get("VISALIGN_FAST", "") not in ("", "0")


def time_calls(fn: Callable[[], Any], repeats: int, *, warmup: int = 3) -> np.ndarray:
    """Wall time of each of ``repeats`` calls of ``fn`` [s], after ``warmup`` calls.

    Args:
        fn: the call to time (no arguments).
        repeats: number of timed calls.
        warmup: untimed calls first (caches, compiled kernels).

    Returns:
        The wall time of each timed call [s], shape (repeats,).
    """
    for _ in range(warmup):
        fn()
    out = np.empty(repeats)
    clock = time.perf_counter
    for i in range(repeats):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out


def summary_us(samples_s: np.ndarray) -> dict[str, float]:
    """Median, p99 and mean [µs] and the count of a timing sample given in seconds."""
    us = np.asarray(samples_s) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(np.mean(us)), "n": int(us.size)}


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str],
                   headers: Sequence[str] | None = None) -> str:
    """Render ``rows`` (dicts) as a Markdown table of ``columns``; floats to 4 digits.

    Args:
        rows: one dict per table row; a missing key gives an empty cell.
        columns: the keys to show, in order.
        headers: column titles (default: the keys).
    """
    heads = list(headers or columns)

    def fmt(v: Any) -> str:
        if isinstance(v, float | np.floating):
            return f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
    lines += ["| " + " | ".join(fmt(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def machine_info() -> dict[str, Any]:
    """Where the numbers were measured: Python, CPU and numpy versions."""
    return {"python": platform.python_version(), "machine": platform.machine(),
            "processor": platform.processor(), "cpus": os.cpu_count(),
            "numpy": np.__version__}


def write_json(path: str | os.PathLike[str] | None, results: dict[str, Any]) -> None:
    """Write ``results`` (plus :func:`machine_info`) as indented JSON to ``path`` if given.

    Parent folders are created; numpy arrays and scalars are converted to lists and numbers.
    """
    if not path:
        return
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"machine": machine_info(), **results}
    out.write_text(json.dumps(payload, indent=2, default=_jsonable) + "\n")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


__all__ = ["is_fast", "machine_info", "markdown_table", "summary_us", "time_calls", "write_json"]
