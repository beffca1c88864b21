"""`visalign demo`: the main job runs end to end and writes its report."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.slow
def test_demo_compare_writes_report(tmp_path):
    """``demo --compare`` exits 0, reports both runs and writes index.html with its figures."""
    out = tmp_path / "report"
    proc = subprocess.run([sys.executable, "-m", "visalign_opt.cli", "demo", "--compare",
                           "--out", str(out)], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path, env={**__import__("os").environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "aligned" in proc.stdout and "slower" in proc.stdout
    page = (out / "index.html").read_text()
    for name in ("frames.png", "misalignment.png", "joints_0.png", "joints_1.png",
                 "internal_force.png"):
        assert (out / name).stat().st_size > 1000
        assert name in page
