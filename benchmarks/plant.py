"""Plant benchmark of :class:`~visalign_opt.sim.StagePlant`.

Wall time per simulated second at a 1 ms control period (today's Karnopp–Stribeck friction and
the LuGre law, alone and as a member of the Monte-Carlo friction family), energy drift and
sub-step refinement error. The MuJoCo peer row needs ``mujoco`` (test extra); without it the
row says "not installed" and the rest runs.

Run ``python benchmarks/plant.py [--json PATH] [--fast]`` or, from a source checkout,
``visalign bench plant``; writes ``results/plant_benchmark.json`` by default.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.pose import Pose2D
from visalign_opt.reporting import markdown_table, write_json
from visalign_opt.sim import PlantParams, StagePlant, draw_friction
from visalign_opt.stage import paper_stage

DEFAULT_JSON = "results/plant_benchmark.json"
TARGET_WALL_PER_SIM_S = 0.1  # ≥ 10× faster than real time
DT = 1e-3
FRICTIONLESS: dict[str, Any] = {"friction_coulomb": 0.0, "friction_static": 0.0,
                                "friction_viscous": 0.0}


def _command(k: int) -> np.ndarray:
    """A smooth open-loop force pattern [N] that keeps the stage well inside its stroke."""
    t = k * DT
    return np.array([9 * math.sin(100 * t), 6 * math.sin(80 * t), -8 * math.sin(100 * t),
                     5 * math.sin(130 * t)])


def _wall_per_sim_second(plant: StagePlant, seconds: float, *, closed_loop: bool) -> float:
    """Wall time [s] per simulated second; open loop replays forces, closed loop runs a PD."""
    n = round(seconds / DT)
    plant.reset()
    commands = [_command(k) for k in range(n)]
    q_ref = plant.stage.inverse(Pose2D(0.5e-3, -0.2e-3, 1e-3))
    kp, kd = 5e5, 1000.0
    state = plant.state
    prev = state.encoders
    t0 = time.perf_counter()
    if closed_loop:
        for _ in range(n):
            enc = state.encoders
            state = plant.step(kp * (q_ref - enc) - kd * (enc - prev) / DT)
            prev = enc
    else:
        for k in range(n):
            plant.step(commands[k])
    return (time.perf_counter() - t0) / seconds


def speed_rows(fast: bool) -> list[dict]:
    """Wall time per simulated second for the default plant and variants."""
    seconds, repeats = (0.2, 2) if fast else (1.0, 7)
    stage = paper_stage()
    variants = {
        "default (4 axes, friction on)": StagePlant(stage),
        "3 axes (X unpowered)": StagePlant(stage, PlantParams.three_axis()),
        "backlash 2 µm": StagePlant(stage, PlantParams(backlash=2e-6)),
        "frictionless": StagePlant(stage, PlantParams(**FRICTIONLESS)),
        "LuGre friction": StagePlant(stage, PlantParams(friction_law="lugre")),
        "LuGre, spread ±30 %, asymmetry, ripple": StagePlant(
            stage, draw_friction(0, lugre_share=1.0).apply(PlantParams())),
        "sub-step / 4": StagePlant(stage, substep=StagePlant(stage).substep / 4),
    }
    _wall_per_sim_second(variants["default (4 axes, friction on)"], 0.01, closed_loop=False)
    rows = []
    for name, plant in variants.items():
        for closed in (False, True):
            walls = [_wall_per_sim_second(plant, seconds, closed_loop=closed)
                     for _ in range(repeats)]
            wall = float(np.median(walls))
            n_sub = plant.substeps(DT)
            rows.append({"case": name, "loop": "PD" if closed else "open", "wall_s": wall,
                         "speedup": 1.0 / wall, "substeps": n_sub,
                         "step_us": wall * 1e6 * DT, "per_substep_ns": wall * 1e9 * DT / n_sub})
    rows.append(_mujoco_row(seconds, repeats))
    return rows


def lugre_cost_ratio(speed: list[dict]) -> dict[str, float]:
    """Wall time of the LuGre plant over the Stribeck (default) one, per loop."""
    wall = {(r["case"], r["loop"]): r.get("wall_s") for r in speed}
    return {loop: wall[("LuGre friction", loop)] / wall[("default (4 axes, friction on)", loop)]
            for loop in ("open", "PD")}


def _mujoco_row(seconds: float, repeats: int) -> dict:
    """The independent MuJoCo model (rigid limbs, 0.25 ms steps) under the same forces."""
    try:
        from visalign_opt.sim.mujoco_model import MujocoStage
    except ImportError:  # optional dependency
        return {"case": "MuJoCo (not installed)", "loop": "open"}
    sim = MujocoStage()
    n = round(seconds / DT)
    commands = [_command(k) for k in range(n)]
    walls = []
    for _ in range(repeats):
        sim.reset()
        t0 = time.perf_counter()
        for k in range(n):
            sim.step(commands[k])
        walls.append((time.perf_counter() - t0) / seconds)
    wall = float(np.median(walls))
    steps = round(DT / sim.model.opt.timestep)
    return {"case": "MuJoCo peer (rigid limbs)", "loop": "open", "wall_s": wall,
            "speedup": 1.0 / wall, "substeps": steps, "step_us": wall * 1e6 * DT,
            "per_substep_ns": wall * 1e9 * DT / steps}


def energy_drift(fast: bool) -> dict:
    """Energy over 1 s of free motion with friction and damping off (no input).

    Drift: least-squares slope of E(t) over one second, relative to E(0); fluctuation: the
    largest |E(t) − E(0)| / E(0) (bounded and second order for the symplectic scheme).
    """
    params = PlantParams(**FRICTIONLESS, limb_damping_ratio=0.0)
    stage = paper_stage()
    out = {}
    for label, divisor in (("default", 1), ("substep/4", 4)):
        plant = StagePlant(stage, params, substep=StagePlant(stage).substep / divisor)
        pose = Pose2D(1e-4, -2e-4, 1e-3)
        plant.reset(pose, carriage=stage.inverse(pose) + [1e-6, -2e-6, 0.5e-6, 1e-6],
                    velocity=[1e-3, -2e-3, 1e-2], carriage_velocity=[1e-3, -1e-3, 2e-3, 0.0])
        e = [plant.energy()]
        for _ in range(200 if fast else 1000):
            plant.step(np.zeros(4))
            e.append(plant.energy())
        e_arr = np.array(e)
        slope = np.polyfit(np.arange(e_arr.size) * DT, e_arr, 1)[0]  # [J/s]
        out[label] = {
            "secular_drift_rel": float(abs(slope) * 1.0 / e_arr[0]),  # per second
            "max_fluctuation_rel": float(np.max(np.abs(e_arr - e_arr[0])) / e_arr[0]),
            "seconds": (len(e_arr) - 1) * DT,
        }
    return out


def _trajectory(params: PlantParams, substep: float, scale: float, n: int) -> np.ndarray:
    plant = StagePlant(params=params, substep=substep)
    out = np.empty((n, 7))
    for k in range(n):
        s = plant.step(scale * _command(k))
        out[k] = np.r_[s.pose.x, s.pose.y, 0.075 * s.pose.phi, s.carriage]
    return out


def refinement(fast: bool) -> list[dict]:
    """Max change of a 0.2 s open-loop trajectory [m] when the sub-step is halved, and order."""
    n = 50 if fast else 200
    h = StagePlant().substep
    rows = []
    for label, params, scale in (
            ("conservative", PlantParams(**FRICTIONLESS, limb_damping_ratio=0.0), 0.3),
            ("frictionless, damped", PlantParams(**FRICTIONLESS), 0.3),
            ("friction on", PlantParams(), 1.0),
            ("friction on, LuGre", PlantParams(friction_law="lugre"), 1.0)):
        a, b, c = (_trajectory(params, h / d, scale, n) for d in (1, 2, 4))
        e1, e2 = float(np.abs(a - b).max()), float(np.abs(b - c).max())
        rows.append({"case": label, "seconds": n * DT, "err_h_vs_h2_m": e1,
                     "err_h2_vs_h4_m": e2, "order": math.log2(e1 / e2) if e2 > 0 else None,
                     "motion_m": float(np.abs(a).max())})
    return rows


def run(fast: bool = False) -> dict:
    """Run all parts; return the results dict."""
    speed = speed_rows(fast)
    default = next(r for r in speed if r["case"].startswith("default") and r["loop"] == "open")
    return {"speed": speed, "lugre_cost_ratio": lugre_cost_ratio(speed),
            "energy": energy_drift(fast), "refinement": refinement(fast),
            "wall_per_sim_second": default["wall_s"], "target_wall_per_sim_second":
            TARGET_WALL_PER_SIM_S, "meets_target": default["wall_s"] <= TARGET_WALL_PER_SIM_S,
            "substep_s": StagePlant().substep, "fast": fast}


@cli_main("plant.py")
def main(argv: Sequence[str] | None = None) -> int:
    """Print the Markdown tables and write JSON (default ``results/plant_benchmark.json``)."""
    args = parse_args(__doc__ or "", argv, default_json=DEFAULT_JSON)
    res = run(args.fast)
    print(markdown_table(res["speed"], ["case", "loop", "wall_s", "speedup", "substeps",
                                        "step_us", "per_substep_ns"],
                         ["plant", "loop", "wall per sim s [s]", "× real time", "sub-steps/ms",
                          "per step [µs]", "per sub-step [ns]"]))
    print()
    energy_rows = [{"case": k, **v} for k, v in res["energy"].items()]
    print(markdown_table(energy_rows, ["case", "seconds", "secular_drift_rel",
                                       "max_fluctuation_rel"],
                         ["sub-step", "span [s]", "energy drift (rel, per s)",
                          "max fluctuation (rel)"]))
    print()
    print(markdown_table(res["refinement"], ["case", "seconds", "err_h_vs_h2_m",
                                             "err_h2_vs_h4_m", "order", "motion_m"],
                         ["plant", "span [s]", "max Δ(h, h/2) [m]", "max Δ(h/2, h/4) [m]",
                          "order", "motion [m]"]))
    ratio = res["lugre_cost_ratio"]
    print(f"\nLuGre / Stribeck plant cost: {ratio['open']:.2f}× open loop, "
          f"{ratio['PD']:.2f}× under the PD loop")
    verdict = "meets" if res["meets_target"] else "MISSES"
    print(f"\n1 s of stage time at 1 ms: {res['wall_per_sim_second'] * 1e3:.1f} ms wall "
          f"({verdict} the ≤ {TARGET_WALL_PER_SIM_S * 1e3:.0f} ms target)")
    write_json(args.json or DEFAULT_JSON, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
