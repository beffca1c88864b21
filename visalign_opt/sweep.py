"""Resumable parameter sweeps through joblib.

Each finished task is appended to a JSON-lines results file as soon as it completes (one line,
flushed and fsynced), keyed by the task's ``key``. A sweep that is interrupted — killed, out of
time, a crashed worker — resumes by running the same call again: tasks whose key is already in
the file are skipped, and a half-written last line is ignored.

Any joblib backend works (``"loky"`` processes by default, ``"threading"``, or ``"dask"`` /
``"ray"`` once their joblib integration is registered, which points a sweep at a cluster).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from joblib import Parallel, delayed, parallel_config

from .exceptions import ParameterError


def load_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Read a results file; a truncated last line (an interrupted write) is dropped."""
    p = Path(path)
    if not p.exists():
        return []
    rows = []
    for line in p.read_text().splitlines():
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut short by an interruption: that task runs again
    return rows


def _drop_partial_tail(path: Path) -> None:
    """Cut a last line that an interruption left without its newline."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def _append(path: Path, row: dict[str, Any]) -> None:
    with path.open("a") as fh:
        fh.write(json.dumps(row, default=float) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def run_sweep(
    task: Callable[[Any], dict[str, Any]],
    items: Sequence[Any],
    keys: Sequence[str],
    *,
    results_path: str | os.PathLike[str],
    n_jobs: int = 1,
    backend: str | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run ``task(item)`` for every item not yet in ``results_path``; return all results.

    Args:
        task: a picklable function returning a JSON-serialisable dict for one item.
        items: the work items (e.g. (scenario, controller) pairs).
        keys: a unique string per item, stored as ``"key"`` in each result row.
        results_path: the JSON-lines file results are appended to (created if absent).
        n_jobs: joblib workers (-1: all cores).
        backend: joblib backend name; None uses joblib's default (loky processes).
        progress: show a tqdm progress bar.

    Returns:
        All result rows for ``keys``, finished earlier or now, in the order of ``items``.
    """
    if len(items) != len(keys) or len(set(keys)) != len(keys):
        raise ParameterError("keys must be unique and one per item", name="keys")
    path = Path(results_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _drop_partial_tail(path)
    done = {row["key"]: row for row in load_results(path) if "key" in row}
    todo = [(k, it) for k, it in zip(keys, items, strict=True) if k not in done]
    if todo:
        config: dict[str, Any] = {"n_jobs": n_jobs}
        if backend is not None:
            config["backend"] = backend
        with parallel_config(**config):
            runner = Parallel(return_as="generator_unordered")
            results: Iterable[dict[str, Any]] = runner(
                delayed(_keyed)(task, k, it) for k, it in todo)
            if progress:
                from tqdm.auto import tqdm

                results = tqdm(results, total=len(todo), desc="sweep", unit="task",
                               initial=0, dynamic_ncols=True)
            for row in results:
                _append(path, row)
                done[row["key"]] = row
    return [done[k] for k in keys if k in done]


def _keyed(task: Callable[[Any], dict[str, Any]], key: str, item: Any) -> dict[str, Any]:
    return {"key": key, **task(item)}
