"""Why a first move misses: what the second look saw, axis by axis, against what caused it.

Each random world (commissioned, the ``qp4`` recipe, one period of drive delay; by default
perturbed with guides from the friction family, as ``monte_carlo.py --perturbed
--friction-family`` draws them: the same worlds for the same ``--n`` and ``--seed``) is aligned
without the hold. For the first move the experiment splits the misalignment the second look
finds into its two sources, each judged against the simulator's truth:

* the first look's *vision error*: the misalignment it measured less the true one at the same
  instant (what the move was told to correct, wrongly);
* the move's *positioning error*: where the encoders put the platform at the second look (the
  controller's own estimate) less the move's target (what the servo, the settle and its
  dither decay left).

A second move is needed when the second look's measured misalignment fails the tolerance
(``TUNING.tolerance``: 1 µm in x and y, 5 µrad in rotation less its 2 µrad guard band); the
table says which axis failed it, whether the true rotation was beyond the guard band too, and
compares both sources between the worlds landed in one move and the others.

Prints the table and writes ``--json`` (default ``results/first_move.json``) with one row per
world.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np
from joblib import Parallel, delayed

from visalign_opt import Pose2D
from visalign_opt._cli_errors import (
    ArgumentParser,
    cli_main,
    n_jobs_int,
    output_file,
    positive_int,
    seed_int,
)
from visalign_opt.metrics import _abs_percentile
from visalign_opt.reporting import is_fast, markdown_table, write_json
from visalign_opt.scenarios import TUNING, Scenario, align_setup, build_setup, random_scenarios

DEFAULT_JSON = "results/first_move.json"


def _um_urad(p: Pose2D, minus: Pose2D | None = None) -> list[float]:
    """``p`` (less ``minus``) as [x µm, y µm, φ µrad]."""
    d = p.as_array() if minus is None else p.as_array() - minus.as_array()
    return (d * 1e6).tolist()


def first_move(scenario_dict: dict[str, Any]) -> dict[str, Any]:
    """One world: its first move's vision and positioning errors, and the second look's verdict.

    Returns a row: ``moves``; ``vision_error`` and ``positioning_error`` [µm, µm, µrad];
    ``second_look_measured`` and ``second_look_true`` (the misalignment then) [µm, µm, µrad];
    ``failed_by`` (``"phi"``, ``"xy"``, ``"both"`` or None: what the second look's measurement
    failed); ``settling_ms`` of the first move; None fields where the loop stopped before a
    second look.
    """
    scenario = Scenario.from_dict(scenario_dict)
    setup = build_setup(scenario, "qp4")
    result = align_setup(setup, final_hold=0.0)
    row: dict[str, Any] = {"scenario": scenario.name, "law": scenario.friction.law,
                           "moves": result.n_moves, "reason": str(result.reason)}
    if len(result.cycles) < 2 or result.cycles[0].target is None:
        return {**row, "vision_error": None, "positioning_error": None,
                "second_look_measured": None, "second_look_true": None, "failed_by": None,
                "settling_ms": None}
    first, second = result.cycles[0], result.cycles[1]
    # a look that moved has a measurement and a target; the simulated rig knows the truth
    assert first.measured is not None and first.true is not None and first.target is not None
    assert second.measured is not None and second.true is not None
    d = second.measured  # the loop's own rule (guard bands included), one axis at a time
    xy_fails = not TUNING.tolerance.met(Pose2D(d.x, d.y, 0.0))
    phi_fails = not TUNING.tolerance.met(Pose2D(0.0, 0.0, d.phi))
    return {**row,
            "vision_error": _um_urad(first.measured, first.true),
            "positioning_error": _um_urad(second.pose_estimate, first.target),
            "second_look_measured": _um_urad(d), "second_look_true": _um_urad(second.true),
            "failed_by": ("both" if xy_fails and phi_fails else "phi" if phi_fails
                          else "xy" if xy_fails else None),
            "settling_ms": first.timing.get("settling", 0.0) * 1e3}


def summarise_first_moves(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The table: for the worlds landed in one move and the others, the two error sources."""
    guard = (TUNING.tolerance.phi - TUNING.tolerance.uncertainty_phi) * 1e6  # [µrad]
    out = []
    looked = [r for r in rows if r["vision_error"] is not None]
    for label, group in (("one move", [r for r in looked if r["moves"] == 1]),
                         ("more moves", [r for r in looked if r["moves"] > 1])):
        vis = [r["vision_error"] for r in group]
        pos = [r["positioning_error"] for r in group]
        failed = [r["failed_by"] for r in group]
        out.append({
            "worlds": label, "n": len(group),
            "failed_by_phi": sum(f in ("phi", "both") for f in failed),
            "failed_by_xy": sum(f in ("xy", "both") for f in failed),
            "true_phi_beyond_guard": sum(abs(r["second_look_true"][2]) > guard for r in group),
            "vision_xy_p90_um": _abs_percentile([max(abs(v[0]), abs(v[1])) for v in vis], 90),
            "vision_phi_p50_urad": _abs_percentile([v[2] for v in vis], 50),
            "vision_phi_p90_urad": _abs_percentile([v[2] for v in vis], 90),
            "positioning_xy_p90_um": _abs_percentile([max(abs(v[0]), abs(v[1])) for v in pos], 90),
            "positioning_phi_p50_urad": _abs_percentile([v[2] for v in pos], 50),
            "positioning_phi_p90_urad": _abs_percentile([v[2] for v in pos], 90),
            "settling_p50_ms": (float(np.median([r["settling_ms"] for r in group]))
                                if group else None),
        })
    return out


@cli_main("first_move.py")
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=positive_int, default=300, help="random worlds (>= 1)")
    parser.add_argument("--seed", type=seed_int, default=0)
    parser.add_argument("--nominal-friction", action="store_true",
                        help="the perturbed worlds' guides on the model's law, not the family's")
    parser.add_argument("--n-jobs", type=n_jobs_int, default=-1,
                        help="joblib workers (-1: all cores; not 0)")
    parser.add_argument("--json", default=DEFAULT_JSON, type=output_file)
    parser.add_argument("--fast", action="store_true", help="a handful of worlds")
    args = parser.parse_args(argv)
    n = 4 if is_fast(args.fast) else args.n
    family = not args.nominal_friction
    worlds = [replace(s, commissioned=True)
              for s in random_scenarios(n, args.seed, perturbed=True, friction_family=family)]
    t0 = time.perf_counter()
    rows = Parallel(n_jobs=args.n_jobs)(delayed(first_move)(s.to_dict()) for s in worlds)
    wall = time.perf_counter() - t0
    summary = summarise_first_moves(rows)
    print(markdown_table(summary, ["worlds", "n", "failed_by_phi", "failed_by_xy",
                                   "true_phi_beyond_guard", "vision_xy_p90_um",
                                   "vision_phi_p50_urad", "vision_phi_p90_urad",
                                   "positioning_xy_p90_um", "positioning_phi_p50_urad",
                                   "positioning_phi_p90_urad", "settling_p50_ms"],
                         ["worlds", "n", "2nd look fails φ", "fails x-y", "true φ > guard",
                          "vision x-y p90 [µm]", "vision φ p50 [µrad]", "vision φ p90 [µrad]",
                          "positioning x-y p90 [µm]", "positioning φ p50 [µrad]",
                          "positioning φ p90 [µrad]", "1st settle p50 [ms]"]))
    print(f"\n{n} worlds in {wall:.1f} s of wall time")
    write_json(args.json, {"summary": summary, "rows": rows, "n_scenarios": n,
                           "seed": args.seed, "friction_family": family, "commissioned": True,
                           "perturbed": True, "wall_s": wall})
    return 0


if __name__ == "__main__":
    sys.exit(main())
