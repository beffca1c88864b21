"""Trajectory benchmark: minimum-time planner vs ruckig's bound and the quintic baselines.

On random rest-to-rest moves (±1 mm, ±1°): duration against the phase-synchronised ruckig
bound, cold and warm compute time of each method side by side, closure drift and limit
utilisation on 10× grid sampling; then 3-axis against 4-axis minimum times under motor-force
limits. ``ruckig`` is a peer for this benchmark only: it needs ``ruckig`` from the test extra
and, without it, says so and exits 2.

Run ``python benchmarks/trajectory.py [--json PATH] [--fast]`` or, from a source checkout,
``visalign bench trajectory``; writes ``results/trajectory_benchmark.json`` by default.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from _common import cli_main, missing_extra, parse_args

from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.reporting import markdown_table, summary_us, time_calls, write_json
from visalign_opt.stage import paper_stage

DEFAULT_JSON = "results/trajectory_benchmark.json"
#: kinematic limits near the drives' capability, so that force limits bind (DESIGN §7)
FORCE_CASE = {"velocity": 0.1, "acceleration": 50.0, "jerk": 1e4}


def _ruckig(q0: np.ndarray, q1: np.ndarray, limits: Any, sync: str) -> tuple[Any, Any, Any]:
    """A ruckig problem for the rest-to-rest joint move; ``sync`` is "Phase" or "Time"."""
    import ruckig

    otg, inp, traj = ruckig.Ruckig(4), ruckig.InputParameter(4), ruckig.Trajectory(4)
    inp.current_position, inp.target_position = list(q0), list(q1)
    inp.max_velocity = list(limits.velocity)
    inp.max_acceleration = list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)
    inp.synchronization = getattr(ruckig.Synchronization, sync)
    return otg, inp, traj


def _ruckig_closure(traj: Any, n: int = 401) -> float:
    """Largest |U + W − V − X| along a ruckig trajectory [m]."""
    worst = 0.0
    for t in np.linspace(0.0, traj.duration, n):
        q = traj.at_time(t)[0]
        worst = max(worst, abs(q[0] + q[2] - q[1] - q[3]))
    return worst


def _utilisation(traj: Any, limits: Any, n_intervals: int) -> dict[str, float]:
    arr = traj.sample_many(np.linspace(0.0, traj.duration, 10 * n_intervals + 1))
    v, a, j = limits.as_matrix()
    return {"velocity": float(np.max(np.abs(arr.qd) / v)),
            "acceleration": float(np.max(np.abs(arr.qdd) / a)),
            "jerk": float(np.max(np.abs(arr.qddd) / j))}


def _moves(rng: np.random.Generator, count: int) -> list[tuple[Pose2D, Pose2D]]:
    scale = np.array([1e-3, 1e-3, math.radians(1.0)])
    return [(Pose2D(*rng.uniform(-1, 1, 3) * scale), Pose2D(*rng.uniform(-1, 1, 3) * scale))
            for _ in range(count)]


def kinematic_case(n_moves: int, n_cold: int, seed: int = 6) -> dict[str, Any]:
    """Durations, compute times, closure and utilisation with the DESIGN §5 limits."""
    from visalign_opt.control.trajectory import (
        KinematicLimits,
        TrajectoryPlanner,
        fastest_quintic,
        quintic_trajectory,
    )

    stage, limits = paper_stage(), KinematicLimits()
    moves = _moves(np.random.default_rng(seed), n_moves)
    planner = TrajectoryPlanner(stage, limits)
    planner.plan(*moves[0])  # the loop re-plans with a planner that has solved before
    rows: list[dict[str, Any]] = []
    for p0, p1 in moves:
        q0, q1 = stage.inverse(p0), stage.inverse(p1)
        otg, inp, rtraj = _ruckig(q0, q1, limits, "Phase")
        t_ruckig = time_calls(cast("Callable[[], Any]",
                                   lambda otg=otg, inp=inp, rtraj=rtraj: otg.calculate(inp, rtraj)),
                              20, warmup=2)
        bound = rtraj.duration
        t0 = time.perf_counter()
        traj = planner.plan(p0, p1)
        t_plan = time.perf_counter() - t0
        t0 = time.perf_counter()
        fq = fastest_quintic(stage, p0, p1, limits)
        t_fq = time.perf_counter() - t0
        util = _utilisation(traj, limits, planner.n)
        rows.append({
            "bound_s": bound, "planner_s": traj.duration, "ratio": traj.duration / bound,
            "fastest_quintic_ratio": fq.duration / bound,
            "paper_quintic_ratio": quintic_trajectory(stage, p0, p1).duration / bound,
            "planner_warm_us": t_plan * 1e6, "ruckig_us": float(np.median(t_ruckig)) * 1e6,
            "fastest_quintic_us": t_fq * 1e6, "iterations": traj.stats["iterations"],
            "closure_planner_m": traj.closure_drift(),
            "closure_fastest_quintic_m": fq.closure_drift(),
            "closure_ruckig_phase_m": _ruckig_closure(rtraj),
            "max_utilisation": max(util.values()), **{f"util_{k}": v for k, v in util.items()},
        })
    # ruckig with time (not phase) synchronisation breaks the closure: measure it on a few
    time_sync_drift = []
    for p0, p1 in moves[:10]:
        otg, inp, rtraj = _ruckig(stage.inverse(p0), stage.inverse(p1), limits,
                                  "Time")
        otg.calculate(inp, rtraj)
        time_sync_drift.append(_ruckig_closure(rtraj))
    cold = []
    for p0, p1 in moves[:n_cold]:
        t0 = time.perf_counter()
        TrajectoryPlanner(stage, limits).plan(p0, p1)
        cold.append(time.perf_counter() - t0)
    build = [TrajectoryPlanner(stage, limits).build_time for _ in range(n_cold)]
    col = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    return {
        "limits": {"velocity": 0.05, "acceleration": 2.0, "jerk": 100.0},
        "n_moves": n_moves, "n_intervals": planner.n, "solver": planner.solver_name,
        "ratio_max": float(col["ratio"].max()), "ratio_median": float(np.median(col["ratio"])),
        "ratio_min": float(col["ratio"].min()),
        "fastest_quintic_ratio_median": float(np.median(col["fastest_quintic_ratio"])),
        "paper_quintic_ratio_median": float(np.median(col["paper_quintic_ratio"])),
        "warm": summary_us(col["planner_warm_us"] * 1e-6),
        "cold_incl_build": summary_us(np.array(cold)),
        "build_only": summary_us(np.array(build)),
        "ruckig": summary_us(col["ruckig_us"] * 1e-6),
        "fastest_quintic": summary_us(col["fastest_quintic_us"] * 1e-6),
        "iterations_median": float(np.median(col["iterations"])),
        "iterations_max": int(col["iterations"].max()),
        "closure_planner_max_m": float(col["closure_planner_m"].max()),
        "closure_fastest_quintic_max_m": float(col["closure_fastest_quintic_m"].max()),
        "closure_ruckig_phase_max_m": float(col["closure_ruckig_phase_m"].max()),
        "closure_ruckig_time_sync_max_m": float(max(time_sync_drift)),
        "utilisation_max": float(col["max_utilisation"].max()),
        "utilisation_min": float(col["max_utilisation"].min()),
        "rows": rows,
    }


def force_case(n_moves: int, seed: int = 7) -> dict[str, Any]:
    """3-axis (X passive) against 4-axis minimum times under motor-force limits."""
    from visalign_opt.control.trajectory import KinematicLimits, TrajectoryPlanner

    stage, limits = paper_stage(), KinematicLimits(**FORCE_CASE)
    planners = {axes: TrajectoryPlanner(stage, limits, dynamics=p)
                for axes, p in ((4, PlantParams()), (3, PlantParams.three_axis()))}
    named = [("pure x 1 mm", Pose2D(), Pose2D(1e-3, 0, 0)),
             ("pure y 1 mm", Pose2D(), Pose2D(0, 1e-3, 0)),
             ("pure phi 1 deg", Pose2D(), Pose2D(0, 0, math.radians(1.0)))]
    named += [(f"random {i}", a, b)
              for i, (a, b) in enumerate(_moves(np.random.default_rng(seed), n_moves))]
    rows: list[dict[str, Any]]
    times: dict[int, list[float]]
    rows, times = [], {3: [], 4: []}
    for name, p0, p1 in named:
        row: dict[str, Any] = {"move": name}
        for axes, planner in planners.items():
            t0 = time.perf_counter()
            traj = planner.plan(p0, p1)
            times[axes].append(time.perf_counter() - t0)
            row[f"T{axes}_ms"] = traj.duration * 1e3
            row[f"peak_u{axes}_N"] = float(np.abs(traj.sample_many(
                np.linspace(0, traj.duration, 401)).u_ff).max())
        row["ratio_3_over_4"] = row["T3_ms"] / row["T4_ms"]
        rows.append(row)
    randoms = np.array([r["ratio_3_over_4"] for r in rows[3:]])
    return {"limits": FORCE_CASE, "force_limit_N": PlantParams().force_limit,
            "rows": rows, "ratio_random_median": float(np.median(randoms)),
            "ratio_random_min": float(randoms.min()), "ratio_random_max": float(randoms.max()),
            # moves long enough to be velocity-limited are equal: the forces do not bind
            "random_4axis_faster_by_0p1pct": int(np.sum(randoms > 1.001)),
            "random_moves": int(randoms.size),
            "plan_4axis": summary_us(np.array(times[4])),
            "plan_3axis": summary_us(np.array(times[3]))}


def min_jerk_case(n_moves: int, seed: int = 8) -> dict[str, Any]:
    """Fixed-duration minimum-jerk plans at 1.2× the bound: compute time and utilisation."""
    from visalign_opt.control.trajectory import KinematicLimits, TrajectoryPlanner, kinematic_bound

    stage, limits = paper_stage(), KinematicLimits()
    planner = TrajectoryPlanner(stage, limits, objective="min_jerk")
    times, util = [], []
    for p0, p1 in _moves(np.random.default_rng(seed), n_moves):
        T = 1.2 * kinematic_bound(stage, p0, p1, limits)
        t0 = time.perf_counter()
        traj = planner.plan(p0, p1, duration=T)
        times.append(time.perf_counter() - t0)
        util.append(max(_utilisation(traj, limits, planner.n).values()))
    return {"duration_factor": 1.2, "solver": planner.solver_name,
            "plan": summary_us(np.array(times)), "utilisation_max": float(max(util))}


def run(fast: bool) -> dict[str, Any]:
    """All three cases; fewer moves in fast mode."""
    return {"kinematic": kinematic_case(10 if fast else 120, 2 if fast else 10),
            "force": force_case(3 if fast else 30),
            "min_jerk": min_jerk_case(3 if fast else 30)}


@cli_main("trajectory.py")
def main(argv: Sequence[str] | None = None) -> int:
    """Print the tables and write JSON (default ``results/trajectory_benchmark.json``)."""
    args = parse_args(__doc__.splitlines()[0], argv, default_json=DEFAULT_JSON)
    if missing_extra("trajectory", "ruckig"):
        return 2
    res = run(args.fast)
    kin, force, mj = res["kinematic"], res["force"], res["min_jerk"]
    print(f"## Minimum time vs ruckig bound ({kin['n_moves']} moves, 50 mm/s, 2 m/s², "
          f"100 m/s³, N = {kin['n_intervals']}, {kin['solver']})\n")
    table = [
        {"method": "ruckig (phase sync)", "T/bound": 1.0, "median_us": kin["ruckig"]["median_us"],
         "p99_us": kin["ruckig"]["p99_us"], "closure_m": kin["closure_ruckig_phase_max_m"]},
        {"method": "planner warm", "T/bound": kin["ratio_max"],
         "median_us": kin["warm"]["median_us"], "p99_us": kin["warm"]["p99_us"],
         "closure_m": kin["closure_planner_max_m"]},
        {"method": "planner cold (build + plan)", "T/bound": kin["ratio_max"],
         "median_us": kin["cold_incl_build"]["median_us"],
         "p99_us": kin["cold_incl_build"]["p99_us"], "closure_m": kin["closure_planner_max_m"]},
        {"method": "fastest quintic", "T/bound": kin["fastest_quintic_ratio_median"],
         "median_us": kin["fastest_quintic"]["median_us"],
         "p99_us": kin["fastest_quintic"]["p99_us"],
         "closure_m": kin["closure_fastest_quintic_max_m"]},
        {"method": "paper quintic 0.6 s", "T/bound": kin["paper_quintic_ratio_median"]},
        {"method": "ruckig (time sync)", "closure_m": kin["closure_ruckig_time_sync_max_m"]},
    ]
    print(markdown_table(table, ["method", "T/bound", "median_us", "p99_us", "closure_m"],
                         ["method", "T / bound (planner: max)", "median µs", "p99 µs",
                          "closure max [m]"]))
    print(f"\nplanner T/bound: min {kin['ratio_min']:.6f}, median {kin['ratio_median']:.6f}, "
          f"max {kin['ratio_max']:.6f} (target ≤ 1.01); limit utilisation on 10× grid: max "
          f"{kin['utilisation_max']:.6f} (target ≤ 1.001); LP solves per plan median "
          f"{kin['iterations_median']:.0f}, max {kin['iterations_max']}")
    print(f"warm median {kin['warm']['median_us'] / 1e3:.2f} ms (target ≤ 10 ms), cold median "
          f"{kin['cold_incl_build']['median_us'] / 1e3:.2f} ms (target ≤ 150 ms), "
          f"{kin['warm']['median_us'] / kin['ruckig']['median_us']:.0f}× ruckig")
    print(f"\n## 3-axis vs 4-axis minimum time under {force['force_limit_N']:g} N force limits "
          f"(v {FORCE_CASE['velocity']} m/s, a {FORCE_CASE['acceleration']} m/s², "
          f"j {FORCE_CASE['jerk']:g} m/s³)\n")
    print(markdown_table(force["rows"][:3] + [{
        "move": f"random ({len(force['rows']) - 3}) median", "ratio_3_over_4":
        force["ratio_random_median"]}], ["move", "T4_ms", "T3_ms", "ratio_3_over_4",
                                         "peak_u4_N", "peak_u3_N"]))
    print(f"\n4-axis faster by > 0.1 % on {force['random_4axis_faster_by_0p1pct']} of "
          f"{force['random_moves']} random moves (the rest are velocity-limited: equal)")
    print(f"force-limited plan time median: 4-axis {force['plan_4axis']['median_us'] / 1e3:.1f}"
          f" ms, 3-axis {force['plan_3axis']['median_us'] / 1e3:.1f} ms; min-jerk at 1.2× bound "
          f"({mj['solver']}): median {mj['plan']['median_us'] / 1e3:.1f} ms, utilisation max "
          f"{mj['utilisation_max']:.4f}")
    write_json(args.json or DEFAULT_JSON, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
