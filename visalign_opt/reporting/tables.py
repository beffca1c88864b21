"""Timing, Markdown tables, JSON output and fast mode, shared by the commands and scripts."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .._validate import as_array, count, flag, output_path, write_text
from ..exceptions import ParameterError


def is_fast(argv_fast: bool = False) -> bool:
    """True when asked for a smoke run: ``--fast`` or the environment variable VISALIGN_FAST=1."""
    return flag(argv_fast, "argv_fast") or os.environ.get("VISALIGN_FAST", "") not in ("", "0")


def time_calls(fn: Callable[[], Any], repeats: int, *, warmup: int = 3) -> np.ndarray:
    """Wall time of each of ``repeats`` calls of ``fn`` [s], after ``warmup`` calls.

    Args:
        fn: the call to time (no arguments).
        repeats: number of timed calls.
        warmup: untimed calls first (caches, compiled kernels).

    Returns:
        The wall time of each timed call [s], shape (repeats,).

    Raises:
        ParameterError: ``fn`` not callable, ``repeats`` not an integer >= 1 or ``warmup``
            not an integer >= 0.
    """
    if not callable(fn):
        raise ParameterError(f"fn must be callable, got {type(fn).__name__}", name="fn")
    repeats = count(repeats, "repeats")
    warmup = count(warmup, "warmup", minimum=0)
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
    """Median, p99 and mean [µs] and the count of a timing sample given in seconds.

    Raises:
        InputError: ``samples_s`` is not a non-empty, finite 1-D array of times.
    """
    us = as_array(samples_s, "samples_s", (None,)) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(np.mean(us)), "n": int(us.size)}


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str],
                   headers: Sequence[str] | None = None) -> str:
    """Render ``rows`` (dicts) as a Markdown table of ``columns``; floats to 4 digits.

    Args:
        rows: one dict per table row; a missing key gives an empty cell.
        columns: the keys to show, in order.
        headers: column titles (default: the keys).

    Raises:
        ParameterError: ``rows`` not a sequence of dicts, ``columns`` not strings, or
            ``headers`` not one per column.
    """
    if isinstance(rows, str | bytes) or not isinstance(rows, Sequence) or not all(
            isinstance(r, Mapping) for r in rows):
        raise ParameterError("rows must be a sequence of dicts", name="rows")
    if isinstance(columns, str | bytes) or not isinstance(columns, Sequence) or not all(
            isinstance(c, str) for c in columns):
        raise ParameterError("columns must be a sequence of strings", name="columns")
    if headers is not None and (isinstance(headers, str | bytes) or not isinstance(
            headers, Sequence) or len(headers) != len(columns)):
        raise ParameterError("headers must be one string per column", name="headers")
    heads = [str(h) for h in (headers or columns)]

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

    NaN and inf are written as ``null`` (they are not JSON).

    Parent folders are created; numpy arrays and scalars are converted to lists and numbers.

    Raises:
        InputError: ``path`` cannot be written (a folder, a parent that is a file, ...).
    """
    if path is None or path == "":
        return
    out = output_path(path, "json")
    if not isinstance(results, Mapping):
        raise ParameterError(f"results must be a dict, got {type(results).__name__}",
                             name="results")
    payload = finite_or_none({"machine": machine_info(), **results})
    write_text(out, json.dumps(payload, indent=2, default=_jsonable) + "\n", "json")


def finite_or_none(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, inf) replaced by None, recursively.

    JSON has no NaN; numpy floats and float arrays become plain floats and lists.
    """
    if isinstance(obj, float | np.floating):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.ndarray) and obj.dtype.kind == "f":
        return [finite_or_none(v) for v in obj.tolist()]
    if isinstance(obj, Mapping):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_or_none(v) for v in obj]
    return obj


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


__all__ = ["finite_or_none", "is_fast", "machine_info", "markdown_table", "summary_us",
           "time_calls", "write_json"]
