"""``visalign replay RUN [--json]``: detect and measure again on a recorded run's frames.

A run recorded with ``visalign align --record RUN`` (or ``align(..., record=RUN)``) is re-run
through the vision and the misalignment fit (:func:`visalign_opt.loop.replay_run`); every
difference from what was recorded is reported. Exit 0 when the run is reproduced, 1 when
anything differs.
"""

from __future__ import annotations

import argparse
import json


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the replay arguments."""
    from .._cli_errors import nonnegative_float

    parser.add_argument("run", help="the folder of a recorded run (visalign align --record)")
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")
    parser.add_argument("--tolerance", type=nonnegative_float, default=1e-12,
                        help="largest misalignment difference counted as reproduced [m or "
                             "rad] (default 1e-12)")


def run(args: argparse.Namespace) -> int:
    """Replay, print the per-look comparison; exit 0 only when reproduced."""
    from ..loop import replay_run

    report = replay_run(args.run, tolerance=args.tolerance)
    print(json.dumps(report.to_dict(), indent=2) if args.json else report.report())
    return 0 if report.reproduced else 1
