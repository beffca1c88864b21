"""The Monte-Carlo script streams its runs to disk and resumes after being killed part-way."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "monte_carlo.py"


def rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    return out


@pytest.mark.slow
def test_killed_monte_carlo_resumes(tmp_path):
    """Kill the sweep after a few runs; the rerun finishes the rest, nothing redone or lost."""
    results, summary = tmp_path / "mc.jsonl", tmp_path / "mc.json"
    cmd = [sys.executable, str(SCRIPT), "--n", "8", "--controllers", "qp4", "--n-jobs", "1",
           "--results", str(results), "--json", str(summary), "--no-progress"]
    env = {k: v for k, v in os.environ.items() if k != "VISALIGN_FAST"}
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(rows(results)) < 2 and proc.poll() is None:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = rows(results)
    assert 2 <= len(first) < 8, "the kill must land part-way"
    done = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    final = rows(results)
    keys = [r["key"] for r in final]
    assert len(keys) == len(set(keys)) == 8  # every scenario once
    assert final[: len(first)] == first  # the runs finished before the kill were kept as they were
    assert json.loads(summary.read_text())["summary"][0]["runs"] == 8
