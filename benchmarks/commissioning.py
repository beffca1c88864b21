"""Commissioning: how well a known rotation measures a machine's stage size.

For each random world (``random_scenarios``: σ = 0.1 % on the true stage size h, base-point
errors, friction ×0.8–1.25; ``--perturbed``: limbs and friction ×0.5–2, masses ±30 % too)
``visalign_opt.scenarios.commission`` rotates that machine ±20 mrad and looks at the marks six
times at each end; the estimate is compared with the simulator's true h (which the
calibration never reads). Per world: true and measured h/h_drawing, error [ppm], the
rotation left by an 8.7 mrad correction before and after (|Δh/h|·8.7 mrad) [µrad], wall time.

Run ``python benchmarks/commissioning.py [--json PATH] [--fast]``; writes
``results/commissioning_benchmark.json`` (``--fast``: 4 worlds, ``..._fast.json``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.reporting import markdown_table, write_json
from visalign_opt.scenarios import commission, random_scenarios

DEFAULT_JSON = "results/commissioning_benchmark.json"
FAST_JSON = "results/commissioning_benchmark_fast.json"
#: the largest rotation a random world asks to correct [rad] (0.5°)
LARGEST_TURN = 8.7e-3


@cli_main("commissioning.py")
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args("Commissioning: the stage size a known rotation measures.", argv,
                      default_json=DEFAULT_JSON)
    rows = []
    for perturbed in (False, True):
        for world in random_scenarios(4 if args.fast else 50, 0, perturbed=perturbed):
            t0 = time.perf_counter()
            measured = commission(world)
            wall = time.perf_counter() - t0
            error = measured / world.h_scale - 1.0
            rows.append({"world": world.name, "perturbed": perturbed,
                         "h_true": world.h_scale, "h_measured": measured,
                         "error_ppm": error * 1e6,
                         "left_before_urad": abs(world.h_scale - 1.0) * LARGEST_TURN * 1e6,
                         "left_after_urad": abs(error) * LARGEST_TURN * 1e6, "wall_s": wall})
    summary = []
    for perturbed in (False, True):
        sel = [r for r in rows if r["perturbed"] == perturbed]
        err = np.array([r["error_ppm"] for r in sel])
        before = np.array([abs(r["h_true"] - 1.0) * 1e6 for r in sel])
        summary.append({"plants": "perturbed" if perturbed else "nominal", "worlds": len(sel),
                        "h_error_rms_ppm": float(np.sqrt(np.mean(before ** 2))),
                        "after_rms_ppm": float(np.sqrt(np.mean(err ** 2))),
                        "after_max_ppm": float(np.max(np.abs(err))),
                        "left_after_max_urad": max(r["left_after_urad"] for r in sel),
                        "wall_median_s": float(np.median([r["wall_s"] for r in sel]))})
    print(markdown_table(summary, ["plants", "worlds", "h_error_rms_ppm", "after_rms_ppm",
                                   "after_max_ppm", "left_after_max_urad", "wall_median_s"],
                         ["plants", "worlds", "h error, drawing [ppm RMS]",
                          "after commissioning [ppm RMS]", "max [ppm]",
                          "rotation left of 8.7 mrad, max [µrad]", "wall [s]"]))
    write_json(args.json or (FAST_JSON if args.fast else DEFAULT_JSON),
               {"summary": summary, "rows": rows, "fast": args.fast})
    return 0


if __name__ == "__main__":
    sys.exit(main())
