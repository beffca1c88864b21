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

from ._validate import choice, integer, output_path
from .exceptions import InputError, ParameterError


def load_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Read a results file; a truncated last line (an interrupted write) is dropped.

    Lines that are not JSON objects (corruption) are skipped like a truncated one.

    Raises:
        InputError: ``path`` is not a path, or is a folder or unreadable.
    """
    if not isinstance(path, str | os.PathLike) or not os.fspath(path):
        raise InputError(f"results_path must be a path, got {path!r}", name="results_path")
    p = Path(path)
    if not p.exists():
        return []
    try:
        text = p.read_text(errors="replace")
    except OSError as err:
        raise InputError(f"cannot read results file {p}: {err.strerror or err}",
                         name="results_path") from err
    rows = []
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            continue  # a line cut short by an interruption: that task runs again
        if isinstance(row, dict):
            rows.append(row)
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
    try:
        with path.open("a") as fh:
            fh.write(json.dumps(row, default=float) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as err:
        raise InputError(f"results_path: cannot append to {path}: {err.strerror or err}",
                         name="results_path") from err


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

    Raises:
        ParameterError: ``task`` not callable, ``keys`` not unique strings one per item,
            ``n_jobs`` 0 or not an integer, an unknown ``backend``.
        InputError: ``results_path`` cannot be written (checked before any task runs).
    """
    if not callable(task):
        raise ParameterError(f"task must be callable, got {type(task).__name__}", name="task")
    for name, seq in (("items", items), ("keys", keys)):
        if isinstance(seq, str | bytes | dict) or not isinstance(seq, Sequence):
            raise ParameterError(f"{name} must be a sequence, got {type(seq).__name__}",
                                 name=name)
    if not all(isinstance(k, str) for k in keys):
        raise ParameterError("keys must be strings", name="keys")
    if len(items) != len(keys) or len(set(keys)) != len(keys):
        raise ParameterError("keys must be unique and one per item", name="keys")
    n_jobs = integer(n_jobs, "n_jobs", minimum=-1024, maximum=1024)
    if n_jobs == 0:
        raise ParameterError("n_jobs must be >= 1, or negative for all cores but |n_jobs| - 1 "
                             "(-1: all cores), not 0", name="n_jobs", value=n_jobs)
    if backend is not None:
        from joblib.parallel import BACKENDS

        choice(backend, "backend", sorted(BACKENDS))
    if not isinstance(progress, bool):
        raise ParameterError(f"progress must be a bool, got {progress!r}", name="progress")
    path = output_path(results_path, "results_path")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _drop_partial_tail(path)
    except OSError as err:
        raise InputError(f"results_path: cannot write {path}: {err.strerror or err}",
                         name="results_path") from err
    done = {row["key"]: row for row in load_results(path) if isinstance(row.get("key"), str)}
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
