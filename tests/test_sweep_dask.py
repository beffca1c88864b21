"""Sweeps on a Dask LocalCluster: the same rows as joblib, a killed worker, resume.

The tasks are defined here and shipped to the workers by value (cloudpickle), so the workers
need not import this test module.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import cloudpickle
import pytest

from visalign_opt.exceptions import InputError, ParameterError
from visalign_opt.sweep import load_results, run_sweep

cloudpickle.register_pickle_by_value(sys.modules[__name__])

# One worker runs these tests, one after the other: each LocalCluster's scheduler serves HTTP on
# port 8787 (even without a dashboard), and a second cluster at the same time finds it taken,
# warns and leaks a socket, which the suite's "error" filter turns into a failed test.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("dask-local-cluster")]

KEYS = [f"w{i:02d}" for i in range(12)]


def square(item):
    """A small task: the square of ``item`` (it also marks, per key, that it ran)."""
    value, marks = item
    Path(marks, f"{value}-{time.monotonic_ns()}").touch()
    time.sleep(0.05)
    return {"value": value, "square": value * value}


def dies_once(item):
    """Like :func:`square`, but the first run of value 5 kills its worker process."""
    value, marks = item
    first = Path(marks, "killed")
    if value == 5 and not first.exists():
        first.touch()
        os._exit(1)  # the worker dies mid-task, mid-sweep
    return square(item)


def _items(marks):
    return [(i, str(marks)) for i in range(len(KEYS))]


def _runs(marks, value):
    return len([p for p in Path(marks).iterdir() if p.name.startswith(f"{value}-")])


def test_local_cluster_gives_the_rows_joblib_gives(tmp_path):
    (tmp_path / "m").mkdir()
    dask_rows = run_sweep(square, _items(tmp_path / "m"), KEYS, scheduler="local",
                          n_workers=2, results_path=tmp_path / "dask.jsonl", progress=False)
    joblib_rows = run_sweep(square, _items(tmp_path / "m"), KEYS, n_jobs=2,
                            results_path=tmp_path / "joblib.jsonl", progress=False)
    assert dask_rows == joblib_rows
    assert [r["square"] for r in dask_rows] == [i * i for i in range(len(KEYS))]


def test_a_killed_worker_loses_and_duplicates_no_row(tmp_path):
    marks = tmp_path / "m"
    marks.mkdir()
    path = tmp_path / "r.jsonl"
    rows = run_sweep(dies_once, _items(marks), KEYS, scheduler="local", n_workers=2,
                     results_path=path, progress=False)
    assert (marks / "killed").exists()  # the worker did die
    written = [json.loads(line)["key"] for line in path.read_text().splitlines()]
    assert sorted(written) == KEYS  # every key once: none lost, none twice
    assert [r["square"] for r in rows] == [i * i for i in range(len(KEYS))]


def test_resume_runs_only_what_is_missing(tmp_path):
    marks = tmp_path / "m"
    marks.mkdir()
    path = tmp_path / "r.jsonl"
    run_sweep(square, _items(marks)[:5], KEYS[:5], n_jobs=1, results_path=path,
              progress=False)
    rows = run_sweep(square, _items(marks), KEYS, scheduler="local", n_workers=2,
                     results_path=path, progress=False)
    assert [r["key"] for r in rows] == KEYS and len(load_results(path)) == len(KEYS)
    assert all(_runs(marks, i) == 1 for i in range(len(KEYS)))  # the first five ran once


def test_bad_cluster_options_are_refused_before_any_work(tmp_path):
    args = (square, _items(tmp_path), KEYS)
    for kwargs, match in (({"scheduler": "local", "backend": "loky"}, "not both"),
                          ({"backend": "dask"}, "needs a Dask client"),
                          ({"n_workers": 2}, "scheduler='local' only"),
                          ({"scheduler": "local", "n_workers": 0}, "n_workers"),
                          ({"scheduler": ""}, "scheduler must be")):
        with pytest.raises(ParameterError, match=match):
            run_sweep(*args, results_path=tmp_path / "r.jsonl", progress=False, **kwargs)
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        run_sweep(*args, results_path=tmp_path / "r.jsonl", progress=False,
                  scheduler="tcp://127.0.0.1:9")
    assert not (tmp_path / "r.jsonl").exists() or not load_results(tmp_path / "r.jsonl")
