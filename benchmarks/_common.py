"""Argument parsing and the test-extra check shared by the benchmark scripts.

Each script in this folder answers one question: it prints Markdown tables and writes JSON
(``results/<name>_benchmark.json`` unless ``--json PATH`` is given); ``--fast`` or
VISALIGN_FAST=1 asks for a smoke run. A script is run as ``python benchmarks/NAME.py`` (its
folder is then first on ``sys.path``, so this module imports as ``_common``) or, from a source
checkout, as ``visalign bench NAME``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from visalign_opt._cli_errors import ArgumentParser, check_output, cli_main, output_file
from visalign_opt.reporting import is_fast

#: how to get the optional peers some benchmarks compare against
TEST_EXTRA = "pip install 'visalign_opt[test]'"


def parse_args(description: str, argv: Sequence[str] | None, *,
               default_json: str | None = None) -> argparse.Namespace:
    """The benchmark arguments: ``--json PATH``, ``--fast`` (or VISALIGN_FAST=1), ``--debug``.

    A bad argument exits 2 with one line on stderr; ``--json`` (or, without it, the script's
    ``default_json``) is checked to be writable before the benchmark runs.

    Args:
        description: the ``--help`` text.
        argv: arguments without the program name (None: ``sys.argv[1:]``).
        default_json: the file written without ``--json``.
    """
    parser = ArgumentParser(description=description)
    parser.add_argument("--json", metavar="PATH", type=output_file,
                        help="write results as JSON to PATH")
    parser.add_argument("--fast", action="store_true", help="few repetitions (smoke run)")
    args = parser.parse_args(argv)
    args.fast = is_fast(args.fast)
    if args.json is None and default_json is not None:
        check_output(default_json, "--json")
    return args


def missing_extra(benchmark: str, *modules: str) -> bool:
    """True (after one line on stderr) when a test-extra module ``benchmark`` needs is missing.

    Args:
        benchmark: the benchmark's name, for the message.
        modules: importable names of the packages it needs (``"ruckig"``, ``"quadprog"``).
    """
    missing = []
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    if missing:
        print(f"the {benchmark} benchmark needs {', '.join(missing)} (test extra): {TEST_EXTRA}",
              file=sys.stderr)
    return bool(missing)


__all__ = ["TEST_EXTRA", "cli_main", "missing_extra", "parse_args"]
