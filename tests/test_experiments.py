"""Every experiment script runs to completion in fast mode (VISALIGN_FAST=1) and writes JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "experiments").glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.stem for s in SCRIPTS])
def test_experiment_script_runs_fast(script, tmp_path):
    """The script exits 0 in fast mode, prints a table and writes valid JSON."""
    env = {**os.environ, "VISALIGN_FAST": "1", "MPLBACKEND": "Agg"}
    out_json = tmp_path / f"{script.stem}.json"
    proc = subprocess.run([sys.executable, str(script), "--json", str(out_json)], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "|" in proc.stdout  # a Markdown table
    assert json.loads(out_json.read_text())
