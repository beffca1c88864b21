"""Stability margin of the QP controller's task loop, and what the bandwidth buys in the loop.

Two measurements per task bandwidth, both on the simulated stage:

1. Linear margin: the frictionless plant (limb compliance kept) holds home while the reference
   is 1 nm off in x. Friction off and a 1 nm step keep the loop linear (no force limit or
   allocation constraint is touched), so the envelope of the error grows or decays by a fixed
   factor per control period: < 1 is a stable loop, 1 the stability boundary.
2. Look-and-move: the default world (Fig. 14 start) and random worlds aligned with the 4-axis
   QP controller at that bandwidth (friction, stiction and geometry errors on): the share
   aligned with the true residual in tolerance, the one-move share, the median tact time.

The linear-margin measurement itself is :mod:`visalign_opt.control.analysis`.

Run ``python benchmarks/loop_margin.py [--json PATH] [--fast]`` or, from a source checkout,
``visalign bench loop_margin``; writes ``results/loop_margin_benchmark.json`` by default.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.control.analysis import growth_per_step
from visalign_opt.reporting import markdown_table, write_json

DEFAULT_JSON = "results/loop_margin_benchmark.json"

#: task bandwidths compared [Hz]
BANDWIDTHS = (40.0, 50.0, 55.0, 60.0, 65.0, 70.0)


def _align_row(scenario: Any, bandwidth: float) -> tuple[bool, int, float]:
    """(aligned with the true residual in tolerance, moves, tact [s]) at ``bandwidth``."""
    from visalign_opt import scenarios as ex
    from visalign_opt.loop import align

    setup = ex.build_setup(scenario, "qp4")
    controller = ex.make_controller("qp4", setup.stage, setup.params, 1e-3,
                                    preload=scenario.qp_preload, bandwidth=bandwidth)
    result = align(setup.plant, setup.scene, controller, setup.plan,
                   tolerance=ex.TUNING.tolerance, max_cycles=5, keep_images=False)
    ok = bool(result.success and ex.TUNING.tolerance.contains(result.final_true))
    return ok, result.n_moves, float(result.tact["total"])


def run(fast: bool = False, *, n_worlds: int = 40, n_jobs: int = -1) -> dict[str, Any]:
    """Measure the margin and the look-and-move figures per bandwidth; return the results."""
    from joblib import Parallel, delayed

    from visalign_opt.scenarios import Scenario, random_scenarios

    bandwidths = (50.0, 60.0, 70.0) if fast else BANDWIDTHS
    worlds = [Scenario()] + random_scenarios(2 if fast else n_worlds, seed=11)
    duration = 0.1 if fast else 0.2
    runs = Parallel(n_jobs=n_jobs)(delayed(_align_row)(w, b) for b in bandwidths for w in worlds)
    rows = []
    for i, bw in enumerate(bandwidths):
        mine = runs[i * len(worlds):(i + 1) * len(worlds)]
        ok = np.array([r[0] for r in mine])
        moves = np.array([r[1] for r in mine])
        tact = np.array([r[2] for r in mine])
        rows.append({
            "bandwidth_hz": bw, "growth_per_ms": growth_per_step(bw, duration=duration),
            "default_moves": int(moves[0]), "default_tact_s": float(tact[0]),
            "true_in_tolerance_rate": float(ok.mean()),
            "one_move_rate": float(np.mean(moves == 1)),
            "tact_p50_s": float(np.median(tact)), "worlds": len(worlds),
        })
    stable = [r["bandwidth_hz"] for r in rows if r["growth_per_ms"] < 1.0]
    return {"rows": rows, "largest_stable_bandwidth_hz": max(stable) if stable else None,
            "fast": fast}


@cli_main("loop_margin.py")
def main(argv: Sequence[str] | None = None) -> int:
    """Print the Markdown table and write JSON (default ``results/loop_margin_benchmark.json``)."""
    args = parse_args(__doc__ or "", argv, default_json=DEFAULT_JSON)
    results = run(args.fast)
    print(markdown_table(
        results["rows"],
        ["bandwidth_hz", "growth_per_ms", "default_moves", "default_tact_s",
         "true_in_tolerance_rate", "one_move_rate", "tact_p50_s"],
        ["bandwidth [Hz]", "error growth per ms (frictionless)", "default world: moves",
         "default world: tact [s]", "true residual in tolerance", "one move",
         "tact p50 [s]"]))
    print(f"\nlargest bandwidth with a decaying linear loop: "
          f"{results['largest_stable_bandwidth_hz']} Hz (of those measured); "
          f"look-and-move over {results['rows'][0]['worlds']} worlds (default first)")
    write_json(args.json or DEFAULT_JSON, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
