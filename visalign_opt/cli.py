"""The ``visalign`` command.

Each subcommand lives in ``visalign_opt.commands.<name>`` (a hyphen in the command is an
underscore in the module's name) with ``configure(parser)`` and
``run(args) -> int``; a subcommand whose module is not part of this build answers
"not available yet" with exit status 2.

Errors follow :mod:`visalign_opt._cli_errors`: a bad argument or a library error is one line
on stderr and exit status 2, a failed alignment exits 1, ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from types import ModuleType

from ._cli_errors import EXIT_ERROR, ArgumentParser, guarded
from ._version import __version__

#: subcommand -> one-line help
COMMANDS: dict[str, str] = {
    "demo": "align the default simulated scenario and write demo_report/",
    "detect": "find the ring and cross centres in an image file",
    "align": "run one look-and-move alignment on the simulated stage",
    "compare": "compare 3-axis and 4-axis control on the same scenarios",
    "replay": "detect and measure again on a recorded run's frames; report any difference",
    "serve": "the operator station: a live web view of the alignment and its JSON API",
    "bench": "run a benchmark of a source checkout (visalign bench --help lists them)",
    "export-controller": "write a controller's step as a self-contained C99 folder",
}


def _load(name: str) -> ModuleType | None:
    module_name = f"{__package__}.commands.{name.replace('-', '_')}"
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name == module_name:
            return None
        raise


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every subcommand registered."""
    parser = ArgumentParser(
        prog="visalign",
        description="Visual mask-panel alignment on a redundant 4PPR stage (simulated or real).")
    parser.add_argument("--version", action="version", version=f"visalign {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        module = _load(name)
        p = sub.add_parser(name, help=help_text, description=help_text, debug_flag="suppress")
        if module is None:
            p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
            p.set_defaults(_run=_not_available(name))
        else:
            module.configure(p)
            p.set_defaults(_run=module.run)
    return parser


def _not_available(name: str):  # noqa: ANN202 - a small closure
    def run(args: argparse.Namespace) -> int:
        print(f"visalign {name}: not available yet in visalign {__version__}", file=sys.stderr)
        return EXIT_ERROR

    return run


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``visalign`` console script; returns the exit status.

    Exit status: 0 success, 1 a failed alignment or detection, 2 a bad argument or a library
    error (one line on stderr), 70 an unexpected error (a bug). ``--help``, ``--version`` and
    argument errors raise :class:`SystemExit` as argparse does.
    """
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra and not hasattr(args, "rest"):
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if args.command is None:
        parser.print_help()
        print("visalign: error: a command is required (see --help)", file=sys.stderr)
        return EXIT_ERROR
    return guarded(f"visalign {args.command}", lambda: args._run(args),
                   debug=bool(getattr(args, "debug", False)))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
