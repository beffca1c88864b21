"""``visalign bench NAME [--json PATH] [--fast]``: run one of the package's benchmarks."""

from __future__ import annotations

import argparse
import importlib
import sys

BENCHMARKS = ("kinematics", "vision", "plant", "qp", "trajectory", "loop_margin")


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the bench arguments."""
    parser.add_argument("name", choices=BENCHMARKS, help="which benchmark to run")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH")
    parser.add_argument("--fast", action="store_true", help="few repetitions (smoke run)")


def run(args: argparse.Namespace) -> int:
    """Dispatch to ``visalign_opt.bench.<name>.main``."""
    module_name = f"visalign_opt.bench.{args.name}"
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name != module_name:
            raise
        print(f"visalign bench {args.name}: not available yet", file=sys.stderr)
        return 2
    argv = (["--json", args.json] if args.json else []) + (["--fast"] if args.fast else [])
    return int(module.main(argv) or 0)
