"""Allocation-QP backends, controller step time and closed-loop internal force.

Four tables:

1. **Backends** on a recorded closed-loop sequence of allocation QPs (a move with a 50 µm base
   error on U, hold and relief, plus a fast move to 10 µm inside the usable stroke, so that
   the stroke rows bind while it brakes): median / p99 solve time per step and the largest
   deviation from the exact optimum (quadprog, a dense Goldfarb–Idnani active-set solver).
2. **Controller step**: the full ``RedundantQPController.step`` (estimate + QP data + solve)
   in closed loop, with the reference pre-sampled (the trajectory's own cost excluded) and
   with the reference sampled live.
3. **Internal force** with the simulator: the paper's 0.6 s quintic
   (:func:`~visalign_opt.control.trajectory.quintic_trajectory`) to (0.75 mm, 0.025 mm, −0.5°),
   50 µm base-point error on limb U, then a hold; the true internal force nᵀf at the end of
   the hold and its peak during the hold, for each controller, with the plant's friction
   nominal and 20 % off the controller's value.
4. **Relief statistics**: |final internal force| of the QP controller over 15 seeded random
   moves, with and without the relief, friction nominal and ±20 %.

Needs ``quadprog`` (the exact reference) and ``proxsuite`` (the ``qpsolvers:proxqp`` backend)
from the test extra; without them it says so and exits 2.

Run ``python benchmarks/qp.py [--json PATH] [--fast]`` or, from a source checkout,
``visalign bench qp``; writes ``results/qp_benchmark.json`` by default.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from _common import cli_main, missing_extra, parse_args

from visalign_opt.control.allocation import BACKENDS, AllocationProblem, RedundantAllocator
from visalign_opt.control.controllers import FourAxisPID, RedundantQPController, ThreeAxisPID
from visalign_opt.control.reference import PoseQuintic, TrajectorySample
from visalign_opt.control.servo import DEFAULT_DT
from visalign_opt.control.trajectory import quintic_trajectory
from visalign_opt.loop import run_from_rest
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.reporting import markdown_table, summary_us, write_json
from visalign_opt.sim.delay import CommandDelay
from visalign_opt.sim.plant import StagePlant
from visalign_opt.stage import Stage, paper_stage

TARGET = Pose2D(0.75e-3, 0.025e-3, math.radians(-0.5))  # DESIGN §7's example move
BASE_ERROR = [[50e-6, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]  # 50 µm on U's base point
DEFAULT_JSON = "results/qp_benchmark.json"


class Presampled:
    """A reference sampled once on the control grid (lookup per step; for timing)."""

    def __init__(self, reference: Any, dt: float, steps: int) -> None:
        self._samples = [reference.sample(k * dt) for k in range(steps)]
        self._dt = dt
        self._duration = reference.duration

    @property
    def duration(self) -> float:
        """The wrapped reference's duration [s]."""
        return self._duration

    def sample(self, t: float) -> TrajectorySample:
        """The sample at the nearest grid point (the last one beyond the grid)."""
        k = min(int(round(t / self._dt)), len(self._samples) - 1)
        return self._samples[k]


def make_plant(stage: Stage, params: PlantParams, *, friction: float = 1.0,
               three_axis: bool = False, base_error: bool = True) -> CommandDelay:
    """The simulated stage (commands one period late): U base error, friction, X unpowered."""
    plant_params = dataclasses.replace(
        params, friction_coulomb=params.friction_coulomb * friction,
        friction_static=params.friction_static * friction,
        powered=(True, True, True, not three_axis))
    true_stage = stage.perturbed(base_offsets=BASE_ERROR) if base_error else stage
    return CommandDelay(StagePlant(stage, plant_params, true_stage=true_stage), 1)


def record_problems(stage: Stage, params: PlantParams, fast: bool) -> list[AllocationProblem]:
    """Allocation QPs met in closed loop: a move + relief, and a move to the stroke's edge."""
    problems: list[AllocationProblem] = []
    edge = RedundantQPController(stage, params).usable_stroke - 10e-6
    moves = [(quintic_trajectory(stage, Pose2D(), TARGET, 0.6), 1.0 if fast else 2.6),
             (PoseQuintic(stage, Pose2D(), Pose2D(edge, 0.0, 0.0), 0.1), 0.6 if fast else 1.0)]
    for reference, t_end in moves:
        ctrl = RedundantQPController(stage, params)
        plant = make_plant(stage, params)
        run_from_rest(plant, ctrl, reference, t_end,
                        on_step=cast("Callable[[int], None]", lambda _k, c=ctrl: problems.append(
                            c.allocator.last_problem())))
    # a smoke run solves every 8th (the backends still meet the move, the relief and the edge)
    return problems[::8] if fast else problems


def backend_table(stage: Stage, params: PlantParams, problems: Sequence[AllocationProblem],
                  backends: Sequence[str]) -> list[dict[str, Any]]:
    """Solve the recorded sequence with each backend (persistent, warm-started in order)."""
    exact = RedundantAllocator(stage, params, backend="qpsolvers:quadprog")
    reference = [exact.solve_problem(p).u for p in problems]
    rows: list[dict[str, Any]] = []
    for name in backends:
        alloc = RedundantAllocator(stage, params, backend=name)
        times, errors, found = np.empty(len(problems)), np.empty(len(problems)), 0
        for k, (problem, ref) in enumerate(zip(problems, reference, strict=True)):
            res = alloc.solve_problem(problem)
            times[k] = res.solve_time
            errors[k] = float(np.max(np.abs(res.u - ref)))
            found += res.found
        s = summary_us(times)
        rows.append({"backend": name, "median_us": s["median_us"], "p99_us": s["p99_us"],
                     "max_error_N": float(errors.max()), "found": found, "n": len(problems)})
    base = next((r for r in rows if r["backend"] == "qpsolvers:osqp"), None)
    for r in rows:
        r["speedup_vs_qpsolvers_osqp"] = (base["median_us"] / r["median_us"]) if base else None
    return rows


def step_table(stage: Stage, params: PlantParams, fast: bool) -> list[dict[str, Any]]:
    """Full controller step time in closed loop.

    The paper's quintic is pre-sampled on the control grid (the controller's own cost) and
    sampled live (plus the trajectory's cost).
    """
    t_end = 1.0 if fast else 3.0
    rows = []
    move = quintic_trajectory(stage, Pose2D(), TARGET, 0.6)
    grid = int(round(t_end / DEFAULT_DT))
    for label, reference in (("pre-sampled", Presampled(move, DEFAULT_DT, grid)),
                             ("live Trajectory.sample", move)):
        for backend in ("daqp", "active-set", "osqp", "qpsolvers:osqp"):
            ctrl = RedundantQPController(stage, params, backend=backend)
            out = run_from_rest(make_plant(stage, params), ctrl, reference, t_end)
            s = summary_us(out.run.traces.step_time)
            rows.append({"case": label, "backend": backend, "median_us": s["median_us"],
                         "p99_us": s["p99_us"]})
    return rows


def internal_force_table(stage: Stage, params: PlantParams, fast: bool) -> list[dict[str, Any]]:
    """End-of-hold and peak internal force per controller, friction nominal and ±20 %."""
    t_end = 3.2  # 0.6 s move, then a 2.6 s hold (the QP's relief ends near 1.9 s)
    controllers: list[tuple[str, bool, Callable[[], Any]]] = [
        ("RedundantQP", False, lambda: RedundantQPController(stage, params, relief=True)),
        ("RedundantQP preload 5 N", False,
         lambda: RedundantQPController(stage, params, preload=5.0, relief=True)),
        ("RedundantQP no relief", False,
         lambda: RedundantQPController(stage, params, relief=False)),
        ("FourAxisPID (PID)", False, lambda: FourAxisPID(stage, params, integral=True)),
        ("FourAxisPID (PD)", False, lambda: FourAxisPID(stage, params, integral=False)),
        ("ThreeAxisPID (X unpowered)", True, lambda: ThreeAxisPID(stage, params)),
        ("RedundantQP 3-axis (X failed)", True,
         lambda: RedundantQPController(stage, params, failed=("X",))),
    ]
    frictions = (1.0,) if fast else (1.0, 1.2, 0.8)
    rows = []
    for friction in frictions:
        for name, three_axis, make in controllers:
            plant = make_plant(stage, params, friction=friction, three_axis=three_axis)
            out = run_from_rest(plant, make(), quintic_trajectory(stage, Pose2D(), TARGET),
                                  t_end)
            rows.append({"controller": name, "plant_friction": friction,
                         "final_internal_N": out.final_internal,
                         "peak_hold_N": out.peak_hold_internal, "finished_s": out.finished_at,
                         "err_x_um": out.error[0] * 1e6, "err_y_um": out.error[1] * 1e6,
                         "err_phi_urad": out.error[2] * 1e6, "stop_hit": out.stop_hit})
    return rows


def relief_statistics(stage: Stage, params: PlantParams, fast: bool) -> list[dict[str, Any]]:
    """Final internal force over random moves (seeded), with and without the relief."""
    rng = np.random.default_rng(2005)
    count = 2 if fast else 15
    goals = [Pose2D(*rng.uniform([-1e-3, -1e-3, -0.005], [1e-3, 1e-3, 0.005]))
             for _ in range(count)]
    rows = []
    for friction in ((1.0,) if fast else (1.0, 1.2, 0.8)):
        for relief in (True, False):
            finals = []
            for goal in goals:
                ctrl = RedundantQPController(stage, params, relief=relief)
                plant = make_plant(stage, params, friction=friction)
                out = run_from_rest(plant, ctrl, PoseQuintic(stage, Pose2D(), goal, 0.6), 2.4)
                finals.append(abs(out.final_internal))
            rows.append({"relief": relief, "plant_friction": friction, "moves": count,
                         "median_abs_N": float(np.median(finals)),
                         "max_abs_N": float(np.max(finals))})
    return rows


@cli_main("qp.py")
def main(argv: Sequence[str] | None = None) -> int:
    """Print the Markdown tables and write JSON (default ``results/qp_benchmark.json``)."""
    args = parse_args("Allocation-QP backends, controller step time and internal force.", argv,
                      default_json=DEFAULT_JSON)
    if missing_extra("qp", "quadprog", "proxsuite"):
        return 2
    stage, params = paper_stage(), PlantParams()
    problems = record_problems(stage, params, args.fast)
    backends = backend_table(stage, params, problems, BACKENDS)
    print(f"## Allocation QP backends ({len(problems)} recorded closed-loop QPs)\n")
    print(markdown_table(backends, ["backend", "median_us", "p99_us", "max_error_N", "found",
                                    "speedup_vs_qpsolvers_osqp"],
                         ["backend", "median µs", "p99 µs", "max |u − u*| N", "found",
                          "× vs qpsolvers osqp"]))
    steps = step_table(stage, params, args.fast)
    print("\n## RedundantQPController.step in closed loop (estimate + QP data + solve)\n")
    print(markdown_table(steps, ["case", "backend", "median_us", "p99_us"],
                         ["reference", "backend", "median µs", "p99 µs"]))
    forces = internal_force_table(stage, params, args.fast)
    print("\n## Internal force after a move + hold, 50 µm base error on U (true nᵀf)\n")
    print(markdown_table(forces, ["controller", "plant_friction", "final_internal_N",
                                  "peak_hold_N", "finished_s", "err_x_um", "err_y_um",
                                  "err_phi_urad", "stop_hit"],
                         ["controller", "plant friction ×", "final N", "peak in hold N",
                          "finished s", "err x µm", "err y µm", "err φ µrad", "hard stop"]))
    stats = relief_statistics(stage, params, args.fast)
    print("\n## RedundantQP: |final internal force| over random moves (50 µm U base error)\n")
    print(markdown_table(stats, ["relief", "plant_friction", "moves", "median_abs_N",
                                 "max_abs_N"],
                         ["relief", "plant friction ×", "moves", "median |nᵀf| N",
                          "max |nᵀf| N"]))
    write_json(args.json or DEFAULT_JSON, {"benchmark": "qp", "fast": args.fast,
                           "scenario": {"target": TARGET.as_array(), "base_error_m": BASE_ERROR,
                                        "rise_time_s": 0.6, "hold_end_s": 3.2},
                           "backends": backends, "controller_step": steps,
                           "internal_force": forces, "relief_statistics": stats})
    return 0


if __name__ == "__main__":
    sys.exit(main())
