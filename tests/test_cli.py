"""The visalign command: help, version, dispatch and the not-available path."""

from __future__ import annotations

import subprocess
import sys

import pytest

from visalign_opt import __version__
from visalign_opt.cli import COMMANDS, main


def test_version(capsys):
    """--version prints the package version."""
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert __version__ in capsys.readouterr().out


def test_help_lists_every_command(capsys):
    """--help names every subcommand."""
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_no_command_prints_help_and_fails(capsys):
    """Without a subcommand the usage is printed and the exit status is non-zero."""
    assert main([]) != 0
    assert "usage" in capsys.readouterr().out


def test_missing_subcommand_module_says_not_available(monkeypatch, capsys):
    """A subcommand whose module is absent answers 'not available yet' with exit 2."""
    import visalign_opt.cli as cli

    monkeypatch.setitem(cli.COMMANDS, "frobnicate", "not built")
    assert main(["frobnicate", "--anything"]) == 2
    assert "not available yet" in capsys.readouterr().err


def test_console_script_runs():
    """The installed entry point runs as a subprocess."""
    out = subprocess.run([sys.executable, "-m", "visalign_opt.cli", "--version"],
                         capture_output=True, text=True, check=True)
    assert __version__ in out.stdout


def test_align_command_aligns_and_writes_json(tmp_path, capsys):
    """`visalign align` with flags in µm aligns the simulated stage and writes its metrics."""
    import json

    out = tmp_path / "m.json"
    assert main(["align", "--dx-um", "300", "--dy-um", "-40", "--dphi-urad", "1000",
                 "--json", str(out)]) == 0
    assert "aligned" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["metrics"]["success"] and abs(data["scenario"]["dx"] - 300e-6) < 1e-15


def test_align_command_beyond_stroke_fails_cleanly(capsys):
    """A correction beyond the stroke exits non-zero with the reason, no traceback."""
    assert main(["align", "--dx-um", "2500", "--dy-um", "0", "--dphi-urad", "7000"]) == 1
    assert "stroke" in capsys.readouterr().out


def test_bench_names_are_the_benchmark_scripts():
    """`visalign bench` offers exactly the scripts in the checkout's benchmarks/ folder."""
    from pathlib import Path

    from visalign_opt.commands.bench import BENCHMARKS, benchmarks_dir

    folder = benchmarks_dir()
    assert folder == Path(__file__).resolve().parents[1] / "benchmarks"
    scripts = {p.stem for p in folder.glob("*.py") if not p.name.startswith("_")}
    assert set(BENCHMARKS) == scripts


def test_bench_runs_a_benchmark_script_of_the_checkout(tmp_path, capsys):
    """`visalign bench kinematics --fast --json PATH` runs benchmarks/kinematics.py's main."""
    import json

    out = tmp_path / "k.json"
    assert main(["bench", "kinematics", "--fast", "--json", str(out)]) == 0
    assert "inverse + jacobian" in capsys.readouterr().out
    assert json.loads(out.read_text())["fast"] is True


def test_bench_outside_a_checkout_says_where_the_benchmarks_are(monkeypatch, capsys):
    """Without benchmarks/ (an installed wheel) the command prints one line and exits 2."""
    import visalign_opt.commands.bench as bench

    monkeypatch.setattr(bench, "benchmarks_dir", lambda: None)
    assert main(["bench", "qp"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "source repository" in err
