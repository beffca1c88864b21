"""``visalign bench qp``: allocation-QP backends, controller step time, closed-loop internal force.

Four tables:

1. **Backends** on a recorded closed-loop sequence of allocation QPs (a move with a 50 µm base
   error on U, hold and relief, plus a move aimed beyond the stroke so that the stroke rows
   bind): median / p99 solve time per step and the largest deviation from the exact optimum
   (quadprog, a dense Goldfarb–Idnani active-set solver).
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
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np

from ..control.allocation import BACKENDS, AllocationProblem, RedundantAllocator
from ..control.controllers import FourAxisPID, RedundantQPController, ThreeAxisPID
from ..control.reference import TrajectorySample
from ..control.trajectory import quintic_trajectory
from ..pose import Pose2D
from ..params import PlantParams
from ..sim.plant import StagePlant
from ..stage import Stage, paper_stage
from .report import markdown_table, parse_args, summary_us, write_json

TARGET = Pose2D(0.75e-3, 0.025e-3, math.radians(-0.5))  # DESIGN §7's example move
BASE_ERROR = [[50e-6, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]  # 50 µm on U's base point


class QuinticMove:
    """Rest-to-rest quintic in pose space (the paper's reference shape), a ``Reference``.

    Joint quantities come from the nominal IK without the stroke check, so a target beyond
    the stroke is allowed (to exercise the stroke limits).

    Args:
        stage: nominal stage for the IK.
        start: start pose.
        goal: goal pose.
        duration: rise time [s].
    """

    def __init__(self, stage: Stage, start: Pose2D, goal: Pose2D, duration: float) -> None:
        self.stage = stage
        self._p0 = start.as_array()
        self._dp = goal.as_array() - self._p0
        self._duration = float(duration)

    @property
    def duration(self) -> float:
        """Rise time [s]."""
        return self._duration

    def sample(self, t: float) -> TrajectorySample:
        """The reference at ``t`` [s], held after the end."""
        T = self._duration
        tau = min(max(t / T, 0.0), 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        sd = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        sdd = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau**2) / T**2
        pose = Pose2D(*(self._p0 + self._dp * s))
        jac = self.stage.jacobian(pose)
        v, a = self._dp * sd, self._dp * sdd
        return TrajectorySample(t, pose, v, a, self.stage.inverse(pose, check=False), jac @ v,
                                jac @ a, np.zeros(4))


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
               three_axis: bool = False, base_error: bool = True) -> StagePlant:
    """The simulated stage: optional U base error, friction scaled, X optionally unpowered."""
    plant_params = dataclasses.replace(
        params, friction_coulomb=params.friction_coulomb * friction,
        friction_static=params.friction_static * friction,
        powered=(True, True, True, not three_axis))
    true_stage = stage.perturbed(base_offsets=BASE_ERROR) if base_error else stage
    return StagePlant(stage, plant_params, true_stage=true_stage)


def run_closed_loop(ctrl: Any, plant: StagePlant, reference: Any, t_end: float, *,
                    dt: float = 1e-3, hold_from: float | None = None,
                    on_step: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Run ``ctrl`` on ``plant`` from rest until ``t_end`` [s] and summarise.

    Returns:
        final and peak (after ``hold_from``) true internal force [N], the time the controller
        first reported finished [s], the true end pose error [µm, µrad], whether any hard stop
        was touched, the largest |carriage| [m], the per-step controller times [s].
    """
    state = plant.reset()
    ctrl.reset(reference, state.encoders, 0.0)
    hold_from = reference.duration if hold_from is None else hold_from
    steps = int(round(t_end / dt))
    times = np.empty(steps)
    peak, finished_at, max_carriage = 0.0, None, 0.0
    clock = time.perf_counter
    for k in range(steps):
        t = k * dt
        t0 = clock()
        u = ctrl.step(t, state.encoders)
        times[k] = clock() - t0
        if on_step is not None:
            on_step(k)
        state = plant.step(u, dt)
        max_carriage = max(max_carriage, float(np.max(np.abs(state.carriage))))
        if t >= hold_from:
            peak = max(peak, abs(state.internal_force))
        if finished_at is None and ctrl.finished(t):
            finished_at = t
    goal = reference.sample(t_end).pose
    return {"final_internal_N": state.internal_force, "peak_hold_N": peak,
            "finished_s": finished_at,
            "error_um": [(state.pose.x - goal.x) * 1e6, (state.pose.y - goal.y) * 1e6,
                         (state.pose.phi - goal.phi) * 1e6],
            "stop_hit": bool(state.stop_hit.any()), "max_carriage_m": max_carriage,
            "step_times_s": times}


def record_problems(stage: Stage, params: PlantParams, fast: bool) -> list[AllocationProblem]:
    """Allocation QPs met in closed loop: a normal move + relief, and a beyond-stroke push."""
    problems: list[AllocationProblem] = []
    moves = [(quintic_trajectory(stage, Pose2D(), TARGET, 0.6), 1.0 if fast else 2.6),
             (QuinticMove(stage, Pose2D(), Pose2D(3.5e-3, 0.0, 0.0), 0.3), 0.6 if fast else 1.0)]
    for reference, t_end in moves:
        ctrl = RedundantQPController(stage, params)
        plant = make_plant(stage, params)
        run_closed_loop(ctrl, plant, reference, t_end,
                        on_step=cast("Callable[[int], None]", lambda _k, c=ctrl: problems.append(
                            c.allocator.last_problem())))
    return problems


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
    for label, reference in (("pre-sampled", Presampled(move, 1e-3, int(t_end * 1e3))),
                             ("live Trajectory.sample", move)):
        for backend in ("daqp", "active-set", "osqp", "qpsolvers:osqp"):
            ctrl = RedundantQPController(stage, params, backend=backend)
            out = run_closed_loop(ctrl, make_plant(stage, params), reference, t_end)
            s = summary_us(out["step_times_s"])
            rows.append({"case": label, "backend": backend, "median_us": s["median_us"],
                         "p99_us": s["p99_us"]})
    return rows


def internal_force_table(stage: Stage, params: PlantParams, fast: bool) -> list[dict[str, Any]]:
    """End-of-hold and peak internal force per controller, friction nominal and ±20 %."""
    t_end = 3.2  # 0.6 s move, then a 2.6 s hold (the QP's relief ends near 1.9 s)
    controllers: list[tuple[str, bool, Callable[[], Any]]] = [
        ("RedundantQP", False, lambda: RedundantQPController(stage, params)),
        ("RedundantQP preload 5 N", False,
         lambda: RedundantQPController(stage, params, preload=5.0)),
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
            out = run_closed_loop(make(), plant, quintic_trajectory(stage, Pose2D(), TARGET),
                                  t_end)
            rows.append({"controller": name, "plant_friction": friction,
                         "final_internal_N": out["final_internal_N"],
                         "peak_hold_N": out["peak_hold_N"], "finished_s": out["finished_s"],
                         "err_x_um": out["error_um"][0], "err_y_um": out["error_um"][1],
                         "err_phi_urad": out["error_um"][2], "stop_hit": out["stop_hit"]})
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
                out = run_closed_loop(ctrl, plant, QuinticMove(stage, Pose2D(), goal, 0.6), 2.4)
                finals.append(abs(out["final_internal_N"]))
            rows.append({"relief": relief, "plant_friction": friction, "moves": count,
                         "median_abs_N": float(np.median(finals)),
                         "max_abs_N": float(np.max(finals))})
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print Markdown tables; write JSON with ``--json PATH``."""
    args = parse_args("Allocation-QP backends, controller step time and internal force.", argv)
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
    write_json(args.json, {"benchmark": "qp", "fast": args.fast,
                           "scenario": {"target": TARGET.as_array(), "base_error_m": BASE_ERROR,
                                        "rise_time_s": 0.6, "hold_end_s": 3.2},
                           "backends": backends, "controller_step": steps,
                           "internal_force": forces, "relief_statistics": stats})
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
