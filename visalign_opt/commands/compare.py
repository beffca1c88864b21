"""``visalign compare``: 3-axis vs 4-axis control on the same simulated scenarios.

Runs every controller of :data:`~visalign_opt.scenarios.CONTROLLERS` on the standard
scenarios (nominal; geometry error; friction ×2; backlash 2 µm; camera noise ×2) or, with
``--family``, a family of :data:`~visalign_opt.worlds.FAMILIES` (payload, backlash, process
force, drive failure, geometry) with its recipes; prints a table, writes JSON and figures
(joint references and errors per cycle, as the paper's Figs. 14-15, and internal-force
traces). Also ``experiments/compare_axes.py``; ``experiments/fourth_axis.py`` runs every
family on many worlds and writes the summary.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from .._cli_errors import ArgumentParser, cli_main
from ..reporting.tables import is_fast, markdown_table, write_json

COLUMNS = ["scenario", "controller", "success", "true_within_tolerance", "cycles", "tact_s",
           "residual_xy_um", "residual_phi_urad", "peak_internal_N", "rms_internal_N",
           "hold_final_internal_N", "peak_motor_N", "stroke_margin_um", "qp_median_us"]
HEADERS = ["scenario", "controller", "ok", "true in tol", "moves", "tact [s]", "resid xy [µm]",
           "resid φ [µrad]", "peak |nᵀf| [N]", "RMS nᵀf [N]", "nᵀf after hold [N]",
           "peak |u| [N]", "stroke margin [µm]", "QP median [µs]"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the compare arguments."""
    from .._cli_errors import output_dir, output_file

    parser.add_argument("--json", metavar="PATH", default="results/compare_axes.json",
                        type=output_file,
                        help="write results as JSON (default results/compare_axes.json)")
    parser.add_argument("--plots", metavar="DIR", default="results/compare_axes",
                        type=output_dir,
                        help="folder for the figures (default results/compare_axes)")
    from ..worlds import FAMILIES

    parser.add_argument("--family", choices=list(FAMILIES), default=None,
                        help="a family of worlds where a fourth axis may pay, instead of the "
                             "standard scenarios")
    parser.add_argument("--fast", action="store_true", help="two scenarios only (smoke run)")
    parser.add_argument("--uncommissioned", action="store_true",
                        help="every recipe positions by the drawing's stage size (default: "
                             "each machine commissioned first; the paper's recipe keeps its "
                             "datasheet model either way)")


def run(args: argparse.Namespace) -> int:
    """Print the table, write JSON and figures."""
    from ..scenarios import STANDARD_SCENARIOS, compare_controllers

    options: dict[str, Any] = {"scenarios": STANDARD_SCENARIOS}
    if args.family is not None:
        from ..worlds import FAMILIES

        family = FAMILIES[args.family]
        options = {"scenarios": family.variants, "controllers": family.recipes}
    if args.uncommissioned:
        options["scenarios"] = tuple(replace(s, commissioned=False)
                                     for s in options["scenarios"])
    results = compare_controllers(fast=is_fast(args.fast), plots=args.plots, **options)
    print(markdown_table(results["rows"], COLUMNS, HEADERS))
    for row in results["rows"]:
        if "error" in row:
            print(f"{row['scenario']}, {row['controller']}: cannot run — {row['error']}")
    write_json(args.json, results)
    return 0


@cli_main("compare_axes.py")
def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``experiments/compare_axes.py`` (errors: see ``_cli_errors``)."""
    parser = ArgumentParser(description=__doc__)
    configure(parser)
    return run(parser.parse_args(argv))
