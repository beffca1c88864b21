"""visalign export-controller: the folder, its vectors replayed, and what it refuses."""

from __future__ import annotations

from pathlib import Path

from visalign_opt.cli import main
from visalign_opt.export.build import PARAMS_SOURCE
from visalign_opt.export.writer import TEMPLATES


def test_export_and_check_replays_the_vectors(tmp_path: Path, capsys) -> None:
    """--check builds the written folder and replays its vectors without a difference."""
    folder = tmp_path / "qp4"
    assert main(["export-controller", str(folder), "--uncommissioned", "--check"]) == 0
    out = capsys.readouterr().out
    assert "0 mismatches" in out
    for name in (*TEMPLATES, "visalign_config.h", PARAMS_SOURCE, "vectors.txt"):
        assert (folder / name).is_file()
    numbers = (folder / PARAMS_SOURCE).read_text()
    assert "    .paper_h = 0.15, " in numbers  # the drawing's stage model
    assert "drawing stage model" in (folder / "vectors.txt").read_text()


def test_failed_drive_recipe_exports(tmp_path: Path, capsys) -> None:
    """qp3 (X failed) exports its own numbers: the failed drive's bounds and dither."""
    folder = tmp_path / "qp3"
    assert main(["export-controller", str(folder), "--controller", "qp3", "--uncommissioned"]
                ) == 0
    numbers = (folder / PARAMS_SOURCE).read_text()
    assert "    .failed = 1, " in numbers
    assert "    .force_lo = {-200.0, -200.0, -200.0, 0.0}, " in numbers


def test_a_bad_folder_is_refused_in_one_line(tmp_path: Path, capsys) -> None:
    """A folder that is a file exits 2 with one line naming it."""
    (tmp_path / "taken").write_text("")
    assert main(["export-controller", str(tmp_path / "taken"), "--uncommissioned"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "expected a folder" in err


def test_joint_pid_recipe_exports_and_replays(tmp_path: Path, capsys) -> None:
    """pid3 (the paper's recipe) exports the joint-PID kind; its vectors replay exactly."""
    folder = tmp_path / "pid3"
    assert main(["export-controller", str(folder), "--controller", "pid3", "--check"]) == 0
    assert "0 mismatches" in capsys.readouterr().out
    numbers = (folder / PARAMS_SOURCE).read_text()
    assert "    .kind = 1, " in numbers and "    .joint_axes = 3, " in numbers
