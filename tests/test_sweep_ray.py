"""Sweeps through Ray's joblib backend: the rows joblib gives, written once, and resume.

The task is shipped to Ray's workers by value (Ray's own copy of cloudpickle), so they need
not import this test module.
"""

from __future__ import annotations

import sys

import pytest
import ray.cloudpickle

from visalign_opt.exceptions import ParameterError
from visalign_opt.sweep import load_results, run_sweep

ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

KEYS = [f"r{i:02d}" for i in range(8)]


def cube(value):
    """A small task with the worker's process id (to see that Ray's workers ran it)."""
    import os

    return {"value": value, "cube": value ** 3, "pid": os.getpid()}


@pytest.mark.slow
def test_ray_gives_the_rows_joblib_gives_and_resumes(tmp_path):
    import os

    path = tmp_path / "ray.jsonl"
    first = run_sweep(cube, list(range(4)), KEYS[:4], backend="ray", n_jobs=2,
                      results_path=path, progress=False)
    assert not ray.is_initialized()  # the local instance it started is shut down
    rows = run_sweep(cube, list(range(8)), KEYS, backend="ray", n_jobs=2, results_path=path,
                     progress=False)
    assert rows[:4] == first  # resumed: the first four were not run again
    written = [r["key"] for r in load_results(path)]
    assert sorted(written[:4]) == KEYS[:4] and sorted(written) == KEYS  # each key once
    joblib_rows = run_sweep(cube, list(range(8)), KEYS, n_jobs=2,
                            results_path=tmp_path / "joblib.jsonl", progress=False)
    strip = [{k: v for k, v in r.items() if k != "pid"} for r in rows]
    assert strip == [{k: v for k, v in r.items() if k != "pid"} for r in joblib_rows]
    assert all(r["pid"] != os.getpid() for r in rows)  # run in Ray's worker processes


def test_ray_options_are_checked_before_any_work(tmp_path):
    with pytest.raises(ParameterError, match="not both"):
        run_sweep(cube, [1], ["a"], backend="ray", scheduler="local",
                  results_path=tmp_path / "x.jsonl")
    assert not (tmp_path / "x.jsonl").exists()
