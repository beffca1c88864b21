"""``visalign demo``: one full alignment of the paper's world on the simulated stage.

The default world is the paper's (:func:`~visalign_opt.worlds.paper_world`): its recipe
measures the Fig. 14 start (IK (132.4, −592.6, −1367.6) µm) and needs two cycles, as in the
paper. The 4-axis QP controller aligns it; ``--compare`` adds the paper's 3-axis recipe (with
the paper's own joint tolerance); ``--world nominal`` runs the Fig. 14 start on a world with
no camera or mark errors. Writes ``demo_report/`` with figures and an ``index.html``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the demo arguments."""
    parser.add_argument("--compare", action="store_true",
                        help="also run the paper's 3-axis recipe on the same stage")
    parser.add_argument("--world", choices=("paper", "nominal"), default="paper",
                        help="the paper's world (default) or the nominal one")
    parser.add_argument("--out", default="demo_report", metavar="DIR",
                        help="report folder (default: demo_report)")
    parser.add_argument("--no-report", action="store_true", help="print only, write no files")
    parser.add_argument("--uncommissioned", action="store_true",
                        help="position by the drawing's stage size instead of the one this "
                             "machine's commissioning measured (the default)")


def run(args: argparse.Namespace) -> int:
    """Align, print the per-cycle report, write the HTML report."""
    from .._cli_errors import check_output
    from ..scenarios import CONTROLLERS, TUNING, Scenario, run_scenario
    from ..worlds import paper_tolerance, paper_world

    if not args.no_report:  # the report folder is checked before the (long) runs
        check_output(args.out, "--out", kind="dir")

    paper = args.world == "paper"
    scenario = paper_world() if paper else Scenario()
    if args.uncommissioned:
        scenario = replace(scenario, commissioned=False)
    names = ["qp4", "pid3"] if args.compare else ["qp4"]
    results = {}
    where = ("the paper's world: marks' midpoint "
             f"{scenario.marks_offset[1] * 1e3:.2f} mm off the rotation centre, lenses "
             f"{(scenario.camera_scale - 1) * 100:.2f} % off their datasheet" if paper
             else "the nominal world")
    print(f"visalign demo — {where}; true correction Δx {scenario.dx * 1e6:.1f} µm, "
          f"Δy {scenario.dy * 1e6:.1f} µm, Δφ {scenario.dphi * 1e3:.4f} mrad; simulated 4PPR "
          "stage, 15 fps cameras")
    for name in names:
        t0 = time.perf_counter()
        # the paper's recipe stops at the paper's own tolerance (4 µm per joint)
        tolerance = paper_tolerance() if name == "pid3" else None
        result, m = run_scenario(scenario, name, keep_images=True, tolerance=tolerance)
        label = f"{name}: {CONTROLLERS[name]}"
        results[label] = result
        print(f"\n== {label}  (computed in {time.perf_counter() - t0:.1f} s)")
        print(result.report())
        if "peak_internal_N" in m:
            print(f"during the moves: peak internal force {m['peak_internal_N']:.1f} N, "
                  f"peak motor force {m['peak_motor_N']:.1f} N")
        if "hold_final_internal_N" in m:
            print(f"after a {TUNING.final_hold:g} s hold{' with relief' if name == 'qp4' else ''}: "
                  f"internal force {m['hold_final_internal_N']:.2f} N (true plant value), "
                  f"platform drift {m['hold_drift_um'] * 1e3:.0f} nm")
    if len(names) > 1:
        fast, slow = (results[k] for k in results)
        if fast.success and slow.success:
            t_fast, t_slow = fast.tact["total"], slow.tact["total"]
            print(f"\ntact time: 4-axis QP {t_fast * 1e3:.0f} ms ({fast.n_moves} move(s), "
                  f"1 µm / 5 µrad) vs paper recipe {t_slow * 1e3:.0f} ms ({slow.n_moves} "
                  f"cycle(s), 4 µm per joint): {t_slow / t_fast:.1f}× slower")
        else:
            print("\nno tact-time ratio: not every run aligned")
    if not args.no_report:
        from ..reporting.html import write_report

        index = write_report(results, args.out)
        print(f"\nreport: {index}")
    return 0 if all(r.success for r in results.values()) else 1
