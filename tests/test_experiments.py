"""Every experiment and benchmark script runs to completion in fast mode and writes JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "experiments").glob("*.py"))
BENCHMARKS = sorted(p for p in (ROOT / "benchmarks").glob("*.py") if not p.name.startswith("_"))
ENV = {**os.environ, "VISALIGN_FAST": "1", "MPLBACKEND": "Agg"}
#: benchmarks whose default result file is not results/NAME_benchmark.json
DEFAULT_STEMS = {"fuzz": "fuzz", "servo_margins": "servo_margins", "servo_steps": "servo_steps"}


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.stem for s in SCRIPTS])
def test_experiment_script_runs_fast(script, tmp_path):
    """The script exits 0 in fast mode, prints a table and writes valid JSON."""
    out_json = tmp_path / f"{script.stem}.json"
    proc = subprocess.run([sys.executable, str(script), "--json", str(out_json)], cwd=tmp_path,
                          env=ENV, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "|" in proc.stdout  # a Markdown table
    assert json.loads(out_json.read_text())


@pytest.mark.parametrize("script", BENCHMARKS, ids=[s.stem for s in BENCHMARKS])
def test_benchmark_script_runs_fast(script, tmp_path):
    """The benchmark exits 0 in fast mode, prints a table and writes its default JSON file.

    No ``--json``: the default result file (relative to the working folder) is the one written.
    """
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=ENV,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "|" in proc.stdout  # a Markdown table
    written = sorted((tmp_path / "results").glob("*.json"))
    stem = DEFAULT_STEMS.get(script.stem, f"{script.stem}_benchmark")
    assert [p.name for p in written] in ([f"{stem}.json"], [f"{stem}_fast.json"])
    assert json.loads(written[0].read_text())


@pytest.mark.parametrize(("name", "module"), [("trajectory", "ruckig"), ("qp", "quadprog")])
def test_benchmark_without_its_test_extra_says_so(name, module, tmp_path):
    """A benchmark whose test-extra peer cannot be imported prints one line and exits 2."""
    script = ROOT / "benchmarks" / f"{name}.py"
    code = (f"import runpy, sys; sys.modules[{module!r}] = None; "
            f"sys.path.insert(0, {str(script.parent)!r}); sys.argv = [{str(script)!r}]; "
            f"runpy.run_path({str(script)!r}, run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=ENV,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert proc.stderr.count("\n") == 1 and module in proc.stderr
    assert not (tmp_path / "results").exists()
