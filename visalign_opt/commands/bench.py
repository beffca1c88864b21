"""``visalign bench NAME [--json PATH] [--fast]``: run ``benchmarks/NAME.py`` of a source checkout.

The benchmarks are scripts in the repository's top-level ``benchmarks/`` folder, not part of
the installed package (some need the test extra: ruckig, quadprog). This command finds that
folder next to the package's source tree and runs the script with :mod:`runpy`; in an installed
wheel there is no such folder, and it says so with exit status 2.
"""

from __future__ import annotations

import argparse
import runpy
import sys
from pathlib import Path

BENCHMARKS = ("kinematics", "vision", "video_detect", "record_replay", "commissioning", "plant",
              "qp", "trajectory", "servo_margins", "servo_steps", "fuzz", "serve", "friction_id",
              "controller_c")


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the bench arguments."""
    from .._cli_errors import output_file

    parser.add_argument("name", choices=BENCHMARKS, help="which benchmark to run")
    parser.add_argument("--json", metavar="PATH", type=output_file,
                        help="write the results as JSON to PATH (default results/NAME_benchmark"
                             ".json)")
    parser.add_argument("--fast", action="store_true", help="few repetitions (smoke run)")


def benchmarks_dir() -> Path | None:
    """The source checkout's ``benchmarks/`` folder, or None when the package is installed.

    It is the sibling of the package folder in a checkout that has its ``pyproject.toml``.
    """
    root = Path(__file__).resolve().parents[2]
    folder = root / "benchmarks"
    if (root / "pyproject.toml").is_file() and folder.is_dir():
        return folder
    return None


def run(args: argparse.Namespace) -> int:
    """Run ``benchmarks/<name>.py``'s ``main(argv)``; exit status 2 outside a source checkout."""
    folder = benchmarks_dir()
    script = folder / f"{args.name}.py" if folder is not None else None
    if script is None or not script.is_file():
        print(f"visalign bench {args.name}: the benchmarks ship with the source repository "
              "(benchmarks/ in a checkout), not with the installed package", file=sys.stderr)
        return 2
    argv = ((["--json", args.json] if args.json else []) + (["--fast"] if args.fast else [])
            + (["--debug"] if getattr(args, "debug", False) else []))
    # a script imports its sibling helpers as when run as `python benchmarks/NAME.py`
    sys.path.insert(0, str(folder))
    try:
        namespace = runpy.run_path(str(script), run_name=f"benchmarks.{args.name}")
        return int(namespace["main"](argv) or 0)
    finally:
        sys.path.remove(str(folder))
