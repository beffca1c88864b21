"""Stability margin of the QP controller's task loop, and what the bandwidth buys in the loop.

Two measurements per task bandwidth, both on the simulated stage:

1. Linear margin: the frictionless plant (limb compliance kept) holds home while the reference
   is 1 nm off in x. Friction off and a 1 nm step keep the loop linear (no force limit or
   allocation constraint is touched), so the envelope of the error grows or decays by a fixed
   factor per control period: < 1 is a stable loop, 1 the stability boundary.
2. Look-and-move: the default world (Fig. 14 start) and random worlds aligned with the 4-axis
   QP controller at that bandwidth (friction, stiction and geometry errors on): the share
   aligned with the true residual in tolerance, the one-move share, the median tact time.

Run ``python experiments/loop_margin_benchmark.py`` or ``visalign bench loop_margin``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .report import markdown_table, parse_args, write_json

DEFAULT_JSON = "results/loop_margin_benchmark.json"

#: task bandwidths compared [Hz]
BANDWIDTHS = (40.0, 50.0, 55.0, 60.0, 65.0, 70.0)


def growth_per_step(bandwidth: float, *, duration: float = 0.2, step: float = 1e-9,
                    dt: float = 1e-3) -> float:
    """Per-period growth factor of the task loop's error on the frictionless plant [-].

    Args:
        bandwidth: task-space bandwidth of :class:`RedundantQPController` [Hz].
        duration: simulated time [s].
        step: reference offset in x [m] (small, so that no limit is touched).
        dt: control period [s].

    Returns:
        exp(slope of log|error envelope| per period): < 1 decays, > 1 grows.
    """
    err = hold_step_error(bandwidth, duration=duration, step=step, dt=dt)
    return envelope_growth(err, window=max(1, int(round(0.005 / dt))))


def hold_step_error(bandwidth: float, *, duration: float = 0.2, step: float = 1e-9,
                    dt: float = 1e-3) -> np.ndarray:
    """The frictionless plant's error x − r [m] after each period, shape (duration / dt,).

    The reference is held ``step`` [m] off home in x; arguments as :func:`growth_per_step`.
    """
    from ..control.controllers import RedundantQPController
    from ..control.reference import HoldReference
    from ..pose import Pose2D
    from ..params import PlantParams
    from ..sim.plant import StagePlant
    from ..stage import paper_stage

    stage = paper_stage()
    frictionless = PlantParams(friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0,
                               encoder_resolution=1e-12)
    plant = StagePlant(stage, frictionless)
    # the controller's model has no friction either (its relief needs a slip level > 0)
    model = replace(frictionless, friction_static=1e-9)
    controller = RedundantQPController(stage, model, dt, relief=False, bandwidth=bandwidth,
                                       settle_max=10.0)
    controller.reset(HoldReference(stage, Pose2D(step, 0.0, 0.0)), plant.state.encoders, t=0.0)
    n = int(round(duration / dt))
    err = np.empty(n)
    for k in range(n):
        state = plant.state
        state = plant.step(controller.step(state.t, state.encoders), dt)
        err[k] = state.pose.x - step
    return err


def envelope_growth(err: np.ndarray, *, window: int = 5, floor: float = 1e-12,
                    ceiling: float = 1e-6) -> float:
    """Per-sample growth factor of an oscillating error's envelope [-].

    The envelope is the peak |err| of each ``window`` samples; its log is fitted by a line
    from the second window (past the step's transient) up to the first window below
    ``floor`` (decayed to round-off) or above ``ceiling`` (grown out of the linear range).

    Args:
        err: error samples, shape (n,), one per control period.
        window: samples per envelope window.
        floor: smallest envelope value used (same unit as ``err``).
        ceiling: largest envelope value used.

    Returns:
        exp(fitted slope per sample): < 1 decays, > 1 grows.
    """
    err = np.abs(np.asarray(err, dtype=float))
    peaks = err[: err.size // window * window].reshape(-1, window).max(axis=1)
    end = 1
    while end < peaks.size and floor < peaks[end] < ceiling:
        end += 1
    if end < 3:  # too few windows: compare the first two
        return float((max(peaks[1], 1e-300) / peaks[0]) ** (1.0 / window))
    t_mid = np.arange(1, end) * window
    slope = np.polyfit(t_mid, np.log(peaks[1:end]), 1)[0]
    return float(math.exp(slope))


def _align_row(scenario: Any, bandwidth: float) -> tuple[bool, int, float]:
    """(aligned with the true residual in tolerance, moves, tact [s]) at ``bandwidth``."""
    from .. import experiments as ex
    from ..loop import align

    setup = ex.build_setup(scenario, "qp4")
    controller = ex.make_controller("qp4", setup.stage, setup.params, 1e-3,
                                    preload=scenario.qp_preload, bandwidth=bandwidth)
    result = align(setup.plant, setup.scene, controller, setup.plan,
                   tolerance=ex.LOOP_TOLERANCE, max_cycles=5, keep_images=False)
    ok = bool(result.success and ex.LOOP_TOLERANCE.contains(result.final_true))
    return ok, result.n_moves, float(result.tact["total"])


def run(fast: bool = False, *, n_worlds: int = 40, n_jobs: int = -1) -> dict[str, Any]:
    """Measure the margin and the look-and-move figures per bandwidth; return the results."""
    from joblib import Parallel, delayed

    from ..experiments import Scenario, random_scenarios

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


def main(argv: Sequence[str] | None = None) -> int:
    """Print the Markdown table and write JSON (default ``results/loop_margin_benchmark.json``)."""
    args = parse_args(__doc__ or "", argv)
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
