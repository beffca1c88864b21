"""Property-based fuzzing of the command line: one line on stderr, exit status 2, no traceback."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fuzzing import FEW, FUZZ
from hypothesis import given
from hypothesis import strategies as st

from visalign_opt.cli import main

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "VISALIGN_FAST": "1", "MPLBACKEND": "Agg"}


def run(fn, argv) -> tuple[int, str, str]:
    """Run ``fn(argv)`` in process; (exit status, stdout, stderr), SystemExit included."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = fn(argv)
        except SystemExit as exc:
            code = exc.code
    return int(code or 0), out.getvalue(), err.getvalue()


def assert_one_line_error(code: int, err: str, *, status: int = 2) -> None:
    """The contract: the exit status, exactly one line on stderr, no traceback."""
    assert code == status, (code, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "internal error" not in err, err


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


#: strings that are not a finite number
not_number = st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e400", "", "x", "1,5", "0x1"]),
                       st.text(max_size=6).filter(lambda s: not _is_number(s)))
#: strings that are not an integer
not_int = st.one_of(st.sampled_from(["1.5", "nan", "", "x", "1e3"]),
                    st.text(max_size=4).filter(lambda s: not s.strip().lstrip("+-").isdigit()))

#: (subcommand, flag, values no run may accept)
BAD_FLAGS = [
    ("align", "--dx-um", not_number), ("align", "--dphi-urad", not_number),
    ("align", "--max-cycles", st.one_of(not_int, st.integers(max_value=0).map(str),
                                        st.integers(1001, 10**9).map(str))),
    ("align", "--seed", st.one_of(not_int, st.integers(max_value=-1).map(str),
                                  st.integers(2**63, 2**80).map(str))),
    ("align", "--friction-scale", st.one_of(not_number, st.floats(-1e9, 0).map(str))),
    ("align", "--backlash-um", st.one_of(not_number, st.floats(-1e9, -1e-6).map(str))),
    ("align", "--controller", st.text(max_size=4).filter(
        lambda s: s not in ("qp4", "qp3", "pid4", "pid3"))),
    ("detect", "--pitch-um", st.one_of(not_number, st.floats(-1e9, 0).map(str))),
    ("detect", "--method", st.text(max_size=5).filter(
        lambda s: s not in ("subpixel", "paper", "ncc", "ncc_rot", "pc", "hough"))),
    ("bench", "name", st.text(min_size=1, max_size=6).filter(
        lambda s: s not in ("kinematics", "vision", "plant", "qp", "trajectory",
                            "servo_margins", "servo_steps", "fuzz", "serve")
        and not s.startswith("-"))),
]


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    from visalign_opt.vision import MarkSpec, render_marks
    from visalign_opt.vision.imageio import write_image

    img, _ = render_marks(MarkSpec(), circle=(250.0, 240.0), cross=(420.0, 240.0), rng=0)
    path = tmp_path_factory.mktemp("cli") / "frame.png"
    write_image(path, img)
    return path


@FUZZ
@given(data=st.data(), index=st.integers(0, len(BAD_FLAGS) - 1))
def test_subcommand_bad_values_are_one_line(frame, data, index):
    """Every bad flag value of every subcommand: exit 2 and one line naming the argument."""
    command, flag, values = BAD_FLAGS[index]
    value = data.draw(values)
    if flag == "name":
        argv = [command, value]
    else:
        argv = [command, *([str(frame)] if command == "detect" else []), f"{flag}={value}"]
    code, _, err = run(main, argv)
    assert_one_line_error(code, err)
    if flag != "name":
        assert flag in err, err


def _script_main(rel: str):
    path = ROOT / rel
    sys.path.insert(0, str(path.parent))
    try:
        spec = importlib.util.spec_from_file_location(f"_fuzz_test_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module.main


SCRIPTS = ["experiments/monte_carlo.py", "experiments/paper_fig14.py",
           "experiments/compare_axes.py"] + [
    f"benchmarks/{p.stem}.py" for p in sorted((ROOT / "benchmarks").glob("*.py"))
    if not p.name.startswith("_")]
MONTE_CARLO = [("--n", st.one_of(not_int, st.integers(max_value=0).map(str))),
               ("--n-jobs", st.one_of(st.just("0"), not_int)),
               ("--backend", st.text(max_size=6).filter(
                   lambda s: s not in ("loky", "threading", "sequential", "multiprocessing"))),
               ("--seed", st.one_of(not_int, st.integers(max_value=-1).map(str))),
               ("--controllers", st.text(min_size=1, max_size=4).filter(
                   lambda s: s not in ("qp4", "qp3", "pid4", "pid3") and not s.startswith("-")))]


@FUZZ
@given(data=st.data(), index=st.integers(0, len(MONTE_CARLO) - 1))
def test_monte_carlo_bad_arguments_exit_2(data, index):
    """monte_carlo.py: --n -5, --n-jobs 0, an unknown backend ... exit 2 with one line."""
    flag, values = MONTE_CARLO[index]
    code, out, err = run(_script_main("experiments/monte_carlo.py"),
                         [f"{flag}={data.draw(values)}"])
    assert_one_line_error(code, err)
    assert flag in err and out == ""


def _bad_outputs(tmp: Path) -> dict[str, str]:
    blocker = tmp / "a_file"
    blocker.write_text("x")
    folder = tmp / "folder.json"
    folder.mkdir(exist_ok=True)
    return {"folder": str(folder), "parent is a file": str(blocker / "out.json"),
            "trailing slash": str(tmp / "new") + "/"}


@pytest.mark.parametrize("script", SCRIPTS, ids=[Path(s).stem for s in SCRIPTS])
@pytest.mark.parametrize("kind", ["folder", "parent is a file", "trailing slash"])
def test_every_script_checks_its_json_path_first(tmp_path, script, kind):
    """Each script refuses an unwritable --json at once: one line, exit 2, nothing written."""
    path = _bad_outputs(tmp_path)[kind]
    code, out, err = run(_script_main(script), ["--json", path])
    assert_one_line_error(code, err)
    assert "--json" in err and out == ""
    assert (tmp_path / "a_file").read_text() == "x" and not (tmp_path / "new").exists()


OUTPUT_OPTIONS = [
    (["align", "--json"], "file"), (["compare", "--fast", "--json"], "file"),
    (["compare", "--fast", "--plots"], "dir"), (["demo", "--out"], "dir"),
    (["bench", "kinematics", "--json"], "file"), (["detect", "FRAME", "--overlay"], "image"),
]


@pytest.mark.parametrize(("argv", "kind"), OUTPUT_OPTIONS,
                         ids=[" ".join(a) for a, _ in OUTPUT_OPTIONS])
def test_output_options_are_checked_before_work(tmp_path, frame, argv, kind):
    """--json, --plots, --out and --overlay: a folder or a file in the way is one line, exit 2."""
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    bad = str(blocker / "out.png") if kind in ("file", "image") else str(blocker)
    argv = [str(frame) if a == "FRAME" else a for a in argv]
    code, out, err = run(main, [*argv, bad])
    assert_one_line_error(code, err)
    assert argv[-1] in err
    assert "aligned" not in out and "compare" not in out  # nothing ran


@FEW
@given(data=st.binary(max_size=300), suffix=st.sampled_from([".png", ".tif", ".bmp"]))
def test_detect_on_corrupt_files_is_one_line(tmp_path_factory, data, suffix):
    """`visalign detect` on random bytes: exit 2 with one line (or 0/1 if they decode)."""
    path = tmp_path_factory.mktemp("bytes") / f"x{suffix}"
    path.write_bytes(data)
    code, _, err = run(main, ["detect", str(path)])
    if code in (0, 1):
        assert "Traceback" not in err
    else:
        assert_one_line_error(code, err)


def test_debug_shows_the_traceback(tmp_path):
    """--debug (before or after the subcommand) adds the traceback to the one-line error."""
    for argv in (["--debug", "detect", str(tmp_path / "none.png")],
                 ["detect", str(tmp_path / "none.png"), "--debug"]):
        code, _, err = run(main, argv)
        assert code == 2 and "Traceback" in err and err.rstrip().endswith("none.png")


def test_no_command_and_unknown_flags_are_one_line():
    """`visalign` alone prints the help and one error line; an unknown flag is one line."""
    code, out, err = run(main, [])
    assert code == 2 and "usage" in out and err.count("\n") == 1
    code, _, err = run(main, ["--frobnicate"])
    assert_one_line_error(code, err)


@pytest.mark.parametrize("argv", [
    [sys.executable, str(ROOT / "experiments" / "monte_carlo.py"), "--n", "-5"],
    [sys.executable, "-m", "visalign_opt.cli", "align", "--seed", "-1"],
    [sys.executable, "-m", "visalign_opt.cli", "detect", "TRUNCATED.png"],
], ids=["monte_carlo --n -5", "visalign align --seed -1", "visalign detect truncated.png"])
def test_real_processes_exit_2_with_one_line(tmp_path, frame, argv):
    """As a real process too: exit status 2, one line on stderr (no codec noise), no stdout."""
    png = frame.read_bytes()
    (tmp_path / "TRUNCATED.png").write_bytes(png[: len(png) // 2])
    proc = subprocess.run(argv, capture_output=True, text=True, env=ENV, cwd=tmp_path,
                          timeout=120)
    assert_one_line_error(proc.returncode, proc.stderr)
    assert proc.stdout == "" and not (tmp_path / "results").exists()
