"""Small task steps from rest with friction: settling to one encoder count, and no hunting.

The redundant controller (designed servo, 0.25 ms, one period of computation delay in the
plant, stiction dither along the internal mode) on the default ``StagePlant`` whose friction
(Coulomb, static and viscous together) is ×0.5, ×1, ×1.5 and ×2 of the nominal model the
controller uses, under each friction law the plant knows: Karnopp–Stribeck (the model's) and
LuGre, whose pre-sliding the controller does not model. The budgets: within ±0.1 µm in
≤ 30 ms at ×0.5-×1.5 and ≤ 45 ms at ×2, no hunting, ≤ 5 N locked along n (no relief runs
here: a move's own settle). Each step (1 µm and 10 µm in x, y, and the same corner
displacement in φ) is commanded as a 5 ms quintic from rest (the library's joint-space
``quintic_trajectory``, the controller's reference; a raw step would ask for an infinite
acceleration); the run lasts 0.1 s more, then 2 s at rest.

Per case, from the simulator's *true* platform pose (φ as the displacement of a corner,
φ · h): the time from the command until the error stays within ±0.1 µm (one encoder count)
for the rest of the run, the largest error over the last 2 s (at rest), the true pose's peak-to-peak
over the last 2 s (hunting shows as motion here), how many encoder readings changed over
the last 2 s, the internal force at the end and its peak (the dither's, in the limbs: near
the carriage-on-limb mode it rings up well beyond the commanded amplitude), and the wall time
of the controller's step inside the running loop (median, p99.9, worst).

Run ``python benchmarks/servo_steps.py [--json PATH] [--fast]``; writes
``results/servo_steps.json`` by default. ``--fast`` holds 0.3 s instead of 2 s.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.control import RedundantQPController
from visalign_opt.control.servo import DEFAULT_DT
from visalign_opt.control.trajectory import quintic_trajectory
from visalign_opt.loop import track
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.reporting import markdown_table, write_json
from visalign_opt.sim import CommandDelay, StagePlant
from visalign_opt.stage import paper_stage

DEFAULT_JSON = "results/servo_steps.json"
#: one encoder count [m]: the settling band
BAND = 1e-7
#: rise time of the commanded step [s]
STEP_SHAPE = 5e-3
#: friction of the true plant relative to the controller's model
FRICTION_FACTORS = (0.5, 1.0, 1.5, 2.0)
#: the plant's friction laws
LAWS = ("stribeck", "lugre")
#: settling budget [ms] at friction up to ×1.5, and beyond
BUDGET_MS, BUDGET_HIGH_MS = 30.0, 45.0
#: the internal force a step may leave locked along n before any relief [N]
LOCKED_MAX = 5.0
#: time after the step before the rest window starts [s]
SETTLE_ALLOWANCE = 0.1
#: step sizes [m] (corner displacement for φ)
SIZES = (1e-6, 10e-6)
AXES = ("x", "y", "phi")


def budget_ms(factor: float) -> float:
    """The settling budget at friction ``factor`` × the model [ms]."""
    return BUDGET_MS if factor <= 1.5 else BUDGET_HIGH_MS


def step_case(axis: str, size: float, factor: float, hold: float,
              law: str = "stribeck") -> dict[str, Any]:
    """One step from rest on the delayed plant; the figures of the module docstring."""
    stage = paper_stage()
    nominal = PlantParams()
    arm = float(stage.paper_h)  # corner displacement per rad
    true = replace(nominal.with_friction(factor), friction_law=law)
    plant = CommandDelay(StagePlant(stage, true), 1)
    controller = RedundantQPController(stage, nominal, DEFAULT_DT, delay=1)
    goal = np.zeros(3)
    goal[AXES.index(axis)] = size / arm if axis == "phi" else size
    reference = quintic_trajectory(stage, Pose2D(), Pose2D(*goal), duration=STEP_SHAPE)
    t0 = time.perf_counter()
    run = track(plant, controller, reference, dt=DEFAULT_DT, timeout=SETTLE_ALLOWANCE + hold,
                stop_when_done=False)
    wall = time.perf_counter() - t0
    tr = run.traces
    t = tr.t - tr.t[0] + DEFAULT_DT  # time since the command [s]
    err = (tr.pose - goal) * np.array([1.0, 1.0, arm])
    worst = np.max(np.abs(err), axis=1)
    outside = np.flatnonzero(worst > BAND)
    settle = 0.0 if outside.size == 0 else (
        float(t[outside[-1] + 1]) if outside[-1] + 1 < t.size else float("inf"))
    rest = t > t[-1] - hold
    motion = np.ptp(tr.pose[rest] * np.array([1.0, 1.0, arm]), axis=0)
    changes = int(np.count_nonzero(np.any(np.diff(tr.encoders[rest], axis=0) != 0, axis=1)))
    step_us = tr.step_time * 1e6
    return {"law": law, "axis": axis, "step_um": size * 1e6, "friction": factor,
            "settle_ms": settle * 1e3, "budget_ms": budget_ms(factor),
            "held_max_err_um": float(worst[rest].max()) * 1e6,
            "held_ptp_um": float(motion.max()) * 1e6, "encoder_changes_at_rest": changes,
            "final_internal_N": float(tr.internal_force[-1]),
            "peak_internal_N": float(np.max(np.abs(tr.internal_force))),
            "step_median_us": float(np.median(step_us)),
            "step_p999_us": float(np.percentile(step_us, 99.9)),
            "step_worst_us": float(step_us.max()), "wall_s": wall}


def run(fast: bool) -> dict[str, Any]:
    """All cases; JSON-ready."""
    hold = 0.3 if fast else 2.0
    rows = [step_case(axis, size, factor, hold, law) for law in LAWS
            for size in SIZES for axis in AXES for factor in FRICTION_FACTORS]
    late = [r for r in rows if r["settle_ms"] > r["budget_ms"]]
    locked = [r for r in rows if abs(r["final_internal_N"]) > LOCKED_MAX]
    return {"hold_s": hold, "band_um": BAND * 1e6, "step_shape_ms": STEP_SHAPE * 1e3,
            "rows": rows, "laws": list(LAWS),
            "worst_settle_ms": max(r["settle_ms"] for r in rows),
            "worst_held_ptp_um": max(r["held_ptp_um"] for r in rows),
            "within_budget": not late,
            "over_budget": [f"{r['law']} {r['axis']} {r['step_um']:g} µm ×{r['friction']:g}: "
                            f"{r['settle_ms']:.1f} ms" for r in late],
            "no_hunting": all(r["encoder_changes_at_rest"] == 0 for r in rows),
            "locked_within_limit": not locked,
            "worst_locked_N": max(abs(r["final_internal_N"]) for r in rows),
            "worst_peak_internal_N": max(r["peak_internal_N"] for r in rows),
            "step_median_us": float(np.median([r["step_median_us"] for r in rows])),
            "step_p999_us_worst_case": max(r["step_p999_us"] for r in rows),
            "step_worst_us": max(r["step_worst_us"] for r in rows)}


@cli_main("servo_steps.py")
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(__doc__.splitlines()[0], argv, default_json=DEFAULT_JSON)
    results = run(args.fast)
    print(f"## Task steps from rest, band ±{BAND * 1e6:g} µm, hold {results['hold_s']:g} s\n")
    print(markdown_table(results["rows"],
                         ["law", "axis", "step_um", "friction", "settle_ms", "budget_ms",
                          "held_max_err_um", "held_ptp_um", "encoder_changes_at_rest",
                          "final_internal_N", "peak_internal_N", "step_median_us",
                          "step_p999_us", "step_worst_us"],
                         ["law", "axis", "step [µm]", "friction ×", "within ±0.1 µm after [ms]",
                          "budget [ms]", "max error at rest [µm]", "p-p at rest [µm]",
                          "encoder changes at rest", "internal force end [N]",
                          "peak |internal force| [N]", "step median [µs]", "step p99.9 [µs]",
                          "step worst [µs]"]))
    print(f"\nworst settling {results['worst_settle_ms']:.1f} ms; over budget: "
          f"{', '.join(results['over_budget']) or 'none'}; "
          f"hunting at rest: {'none' if results['no_hunting'] else 'YES'}; "
          f"worst locked {results['worst_locked_N']:.2f} N; controller step median "
          f"{results['step_median_us']:.1f} µs, worst {results['step_worst_us']:.0f} µs")
    out = Path(args.json or DEFAULT_JSON)
    write_json(out, results)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
