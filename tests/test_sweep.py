"""The resumable sweep: results stream to disk, an interrupted sweep resumes without loss."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from visalign_opt.exceptions import InputError, ParameterError
from visalign_opt.sweep import load_results, run_sweep


def square(x: int) -> dict:
    return {"x": x, "y": x * x, "pid": os.getpid()}


def test_sweep_runs_every_item_once(tmp_path):
    """Every item runs once; a second call redoes nothing."""
    path = tmp_path / "r.jsonl"
    rows = run_sweep(square, list(range(6)), [f"k{i}" for i in range(6)], results_path=path,
                     n_jobs=2, backend="threading", progress=False)
    assert [r["y"] for r in rows] == [i * i for i in range(6)]
    before = path.read_text()
    run_sweep(square, list(range(6)), [f"k{i}" for i in range(6)], results_path=path,
              progress=False)
    assert path.read_text() == before


def test_truncated_last_line_is_rerun(tmp_path):
    """A half-written last line is ignored and that task runs again."""
    path = tmp_path / "r.jsonl"
    path.write_text(json.dumps({"key": "k0", "x": 0, "y": 0}) + "\n" + '{"key": "k1", "x"')
    rows = run_sweep(square, [0, 1], ["k0", "k1"], results_path=path, progress=False)
    assert [r["y"] for r in rows] == [0, 1]
    assert len(load_results(path)) == 2


SCRIPT = textwrap.dedent("""
    import sys, time
    from visalign_opt.sweep import run_sweep

    def slow(x):
        time.sleep(0.05)
        return {"x": x}

    if __name__ == "__main__":
        n = int(sys.argv[2])
        run_sweep(slow, list(range(n)), [f"k{i}" for i in range(n)], results_path=sys.argv[1],
                  n_jobs=2, progress=False)
""")


@pytest.mark.slow
def test_killed_sweep_resumes_without_redoing_or_losing(tmp_path):
    """Kill a process-pool sweep part-way; the rerun completes it with no duplicate or loss."""
    script = tmp_path / "sweep_script.py"
    script.write_text(SCRIPT)
    path = tmp_path / "r.jsonl"
    n = 120
    proc = subprocess.Popen([sys.executable, str(script), str(path), str(n)],
                            start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline and len(load_results(path)) < 10:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = {r["key"] for r in load_results(path)}
    assert 10 <= len(first) < n, "the kill must land part-way"
    subprocess.run([sys.executable, str(script), str(path), str(n)], check=True, timeout=120)
    rows = load_results(path)
    keys = [r["key"] for r in rows]
    assert sorted(keys) == sorted(f"k{i}" for i in range(n))  # nothing lost, nothing twice
    assert set(keys[: len(first)]) == first  # finished rows were kept, not rewritten


def test_rows_round_trip_through_parquet_and_draw(tmp_path):
    """Sweep rows written as Parquet read back equal (nested values as JSON); the figure."""
    from visalign_opt.reporting import plot_sweep
    from visalign_opt.sweep import read_parquet, write_parquet

    rows = [{"key": f"k{i}", "controller": ("qp4", "pid3")[i % 2], "success": i != 3,
             "cycles": 1 + i % 3, "tact_s": 0.2 + 0.01 * i, "hold_final_internal_N": 0.5 - i,
             "trace": [i, i + 1]} for i in range(8)]
    rows[5].pop("hold_final_internal_N")  # a key a row lacks is null there
    back = read_parquet(write_parquet(rows, tmp_path / "rows.parquet"))
    assert [r["key"] for r in back] == [r["key"] for r in rows]
    assert back[5]["hold_final_internal_N"] is None
    assert back[2]["trace"] == "[2, 3]" and back[2]["tact_s"] == pytest.approx(0.22)
    assert all(b["success"] == r["success"] and b["cycles"] == r["cycles"]
               for b, r in zip(back, rows, strict=True))
    assert plot_sweep(back, tmp_path / "sweep.png").stat().st_size > 1000


def test_parquet_refuses_what_it_cannot_write_or_read(tmp_path):
    from visalign_opt.sweep import read_parquet, write_parquet

    with pytest.raises(ParameterError):
        write_parquet("rows", tmp_path / "r.parquet")
    with pytest.raises(InputError):
        write_parquet([{"a": 1}], tmp_path / "r.csv")  # not a .parquet name
    with pytest.raises(InputError):
        write_parquet([{"a": 1}, {"a": "x"}], tmp_path / "r.parquet")  # mixed column
    (tmp_path / "junk.parquet").write_bytes(b"not parquet")
    for bad in (tmp_path / "missing.parquet", tmp_path / "junk.parquet"):
        with pytest.raises(InputError):
            read_parquet(bad)
