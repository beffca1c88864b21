"""The resumable sweep: results stream to disk, an interrupted sweep resumes without loss."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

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
