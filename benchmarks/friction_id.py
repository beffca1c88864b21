"""Online friction identification over a shift: per-carriage F_c, F_s, σ, v_s after 1-5 panels.

Each world is one machine: the 4-axis QP set-up of the loop (``build_setup(..., "qp4")``,
0.25 ms, one period of drive delay) on a ``StagePlant`` whose friction is ×0.5–×2 of the
nominal model (log-uniform), with a per-carriage spread ×0.7–×1.3 (``friction_scale``: Coulomb,
static and viscous of a carriage together), a Stribeck velocity ×0.5–×2 of nominal, a payload
of 0–30 kg (known to the controller, as ``Scenario.payload_mass`` is), a constant process
wrench (|F_x|, |F_y| ≤ 10 N, |M_z| ≤ 0.5 N m, unknown to everyone), and the geometry errors of
``random_scenarios`` (base offset of U, stage size). Five panels are aligned in a row by the
look-and-move loop (``align_setup``, each with its 1.2 s hold and relief after alignment),
each a random misalignment of ``random_scenarios`` (±1 mm, ±0.5°) from wherever the
previous panel left the stage.

Two identifiers (:class:`~visalign_opt.control.FrictionIdentifier`, default settings, built
with the nominal parameters) run inside the loop on the forces the drives applied and the
encoders: ``moves`` sees only the alignment moves and their settling (the panel as the
issue defines it: the hold is skipped, with :meth:`interrupt` at each gap); ``shift`` sees
every period, holds included. After each panel the estimates are compared with the plant's
true per-carriage parameters; the relative error is reported as the median over worlds of
each carriage's |error| (the worst carriage), and the p90 over all carriages and worlds.
Also: how often the true value lies within ±2 reported standard deviations, the internal
force the identified offset reads from the encoders at the end of each hold against the
plant's true nᵀf, and the wall time of every ``update`` inside the running loop.

Run ``python benchmarks/friction_id.py [--json PATH] [--fast] [--worlds N]``; writes
``results/friction_id_benchmark.json`` (``--fast``: 2 worlds, 2 panels, ``..._fast.json``).
"""

from __future__ import annotations

import gc
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from _common import cli_main

from visalign_opt._cli_errors import ArgumentParser, output_file
from visalign_opt.control import FrictionIdentifier
from visalign_opt.control.reference import HoldReference
from visalign_opt.reporting import is_fast, markdown_table, write_json
from visalign_opt.scenarios import align_setup, build_setup, random_scenarios
from visalign_opt.sim import CommandDelay, ProcessForce, StagePlant

DEFAULT_JSON = "results/friction_id_benchmark.json"
FAST_JSON = "results/friction_id_benchmark_fast.json"
PANELS = 5
WORLDS = 16
PARAMETERS = ("coulomb", "static", "viscous", "stribeck_velocity")


class _Recorder:
    """The outermost plant: feeds both identifiers every period and times ``update``."""

    def __init__(self, plant: Any, controller: Any, moves: FrictionIdentifier,
                 shift: FrictionIdentifier) -> None:
        self.plant, self.controller = plant, controller
        self.moves, self.shift = moves, shift
        self.times: list[float] = []
        self.stream: list[tuple[np.ndarray, np.ndarray]] = []
        self._in_hold = False

    @property
    def state(self) -> Any:
        return self.plant.state

    def step(self, u: object, dt: float = 1e-3, **options: Any) -> Any:
        state = self.plant.step(u, dt, **options)
        hold = isinstance(self.controller.reference, HoldReference)
        if hold != self._in_hold:
            self._in_hold = hold
            self.moves.interrupt()  # the hold is a gap in what ``moves`` sees
        u_applied, q = state.u_applied, state.encoders
        t0 = time.perf_counter()
        self.shift.update(u_applied, q)
        self.times.append(time.perf_counter() - t0)
        self.stream.append((u_applied, q))
        if not hold:
            self.moves.update(u_applied, q)
        return state

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        return self.plant.reset(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.plant, name)


def world(index: int, panels: int, seed: int) -> dict[str, Any]:
    """One machine through ``panels`` panels; the errors after each panel."""
    rng = np.random.default_rng([seed, index])
    scenarios = random_scenarios(panels, seed=int(rng.integers(2**31)))
    factor = float(2.0 ** rng.uniform(-1.0, 1.0))
    spread = rng.uniform(0.7, 1.3, 4)
    vs_factor = float(2.0 ** rng.uniform(-1.0, 1.0))
    payload = float(rng.uniform(0.0, 30.0))
    wrench = (float(rng.uniform(-10, 10)), float(rng.uniform(-10, 10)),
              float(rng.uniform(-0.5, 0.5)))
    first = replace(scenarios[0], payload_mass=payload, friction_scale=1.0)
    setup = build_setup(first, "qp4")
    nominal = setup.params
    inner = setup.plant
    while not isinstance(inner, StagePlant):
        inner = inner.plant
    true = replace(nominal.with_friction(factor), friction_scale=tuple(float(s) for s in spread),
                   stribeck_velocity=nominal.stribeck_velocity * vs_factor)
    plant = CommandDelay(ProcessForce(StagePlant(setup.stage, true, true_stage=inner.true_stage),
                                      wrench), 1)
    truth = {"coulomb": true.friction_coulomb * spread, "static": true.friction_static * spread,
             "viscous": true.friction_viscous * spread,
             "stribeck_velocity": np.full(4, true.stribeck_velocity)}
    ids = {name: FrictionIdentifier(setup.stage, nominal, setup.controller.dt)
           for name in ("moves", "shift")}
    rec = _Recorder(plant, setup.controller, ids["moves"], ids["shift"])
    rows = []
    for p, scenario in enumerate(scenarios):
        panel = replace(build_setup(replace(scenario, payload_mass=payload), "qp4"),
                        plant=rec, controller=setup.controller)
        result = align_setup(panel)
        state = plant.state
        row: dict[str, Any] = {"panel": p + 1, "aligned": bool(result.success)}
        for name, fid in ids.items():
            est = fid.estimate
            for par in PARAMETERS:
                value, std = getattr(est, par), getattr(est, par + "_std")
                row[f"{name}_{par}_err"] = (value / truth[par] - 1.0).tolist()
                row[f"{name}_{par}_in2sd"] = (np.abs(value - truth[par]) <= 2 * std).tolist()
            row[f"{name}_windows"] = est.windows.tolist()
            s_hat, s_std = fid.internal_force(state.encoders)
            row[f"{name}_internal_err_N"] = s_hat - state.internal_force
            row[f"{name}_internal_std_N"] = s_std
        rows.append(row)
    times = np.asarray(rec.times)
    return {"world": index, "friction": factor, "spread": spread.tolist(),
            "stribeck_factor": vs_factor, "payload_kg": payload, "process_wrench": wrench,
            "panels": rows, "update_us": times * 1e6, "stream": rec.stream,
            "nominal": nominal, "stage": setup.stage}


def summarise(worlds: list[dict[str, Any]], panels: int) -> list[dict[str, Any]]:
    """One row per identifier, panel count and parameter."""
    rows = []
    for name in ("moves", "shift"):
        for p in range(panels):
            for par in PARAMETERS:
                err = np.abs(np.array([w["panels"][p][f"{name}_{par}_err"] for w in worlds]))
                cover = np.array([w["panels"][p][f"{name}_{par}_in2sd"] for w in worlds])
                internal = np.abs([w["panels"][p][f"{name}_internal_err_N"] for w in worlds])
                rows.append({
                    "data": name, "panels": p + 1, "parameter": par,
                    "median_err_pct_worst_carriage": float(np.max(np.median(err, axis=0)))
                    * 100,
                    "median_err_pct": float(np.median(err)) * 100,
                    "p90_err_pct": float(np.percentile(err, 90)) * 100,
                    "within_2sd_pct": float(np.mean(cover)) * 100,
                    "internal_err_median_N": float(np.median(internal)),
                })
    return rows


def replay_times(w: dict[str, Any], repeats: int = 3) -> dict[str, float]:
    """``update`` timed on a recorded stream in a tight loop (garbage collector off) [µs].

    What the step costs without the simulator and controller around it; the steps that
    close a window (and add it to the normal equations) are reported on their own.
    """
    fid = FrictionIdentifier(w["stage"], w["nominal"])
    stream = w["stream"]
    times = np.empty((repeats, len(stream)))
    cpu = np.empty(len(stream))
    clock, cpu_clock = time.perf_counter, time.thread_time_ns
    gc.disable()
    try:
        for r in range(repeats):
            fid.reset()
            for j, (u, q) in enumerate(stream):
                t0 = clock()
                fid.update(u, q)
                times[r, j] = clock() - t0
        # the thread's CPU time: what the step costs when the scheduler does not take the
        # core away (this clock is a system call: its own ~0.3 µs are included)
        fid.reset()
        for j, (u, q) in enumerate(stream):
            c0 = cpu_clock()
            fid.update(u, q)
            cpu[j] = cpu_clock() - c0
    finally:
        gc.enable()
    times *= 1e6
    cpu *= 1e-3
    closing = (np.arange(len(stream)) - 2) % fid.window == fid.window - 1
    closing[:2] = False
    t0 = clock()
    for _ in range(20):
        fid._solve()  # what ``estimate`` costs after new data
    solve = (clock() - t0) / 20 * 1e6
    return {"median": float(np.median(times)), "p99_9": float(np.percentile(times, 99.9)),
            "max": float(times.max()),
            "window_close_median": float(np.median(times[:, closing])),
            "window_close_p99_9": float(np.percentile(times[:, closing], 99.9)),
            "cpu_median": float(np.median(cpu)), "cpu_p99_9": float(np.percentile(cpu, 99.9)),
            "cpu_max": float(cpu.max()),
            "steps": int(times.size), "estimate_solve_us": solve}


def run(n_worlds: int, panels: int, seed: int = 0) -> dict[str, Any]:
    """All worlds; JSON-ready."""
    t0 = time.perf_counter()
    worlds = [world(i, panels, seed) for i in range(n_worlds)]
    replay = replay_times(worlds[0])
    for w in worlds:
        for key in ("stream", "nominal", "stage"):
            w.pop(key)
    times = np.concatenate([w.pop("update_us") for w in worlds])
    rows = summarise(worlds, panels)
    last = {r["parameter"]: r for r in rows if r["data"] == "moves" and r["panels"] == panels}
    return {
        "worlds": n_worlds, "panels": panels, "seed": seed, "rows": rows,
        "update_us": {"median": float(np.median(times)),
                      "p99_9": float(np.percentile(times, 99.9)), "max": float(times.max()),
                      "steps": int(times.size)},
        "update_replay_us": replay,
        "coulomb_median_err_pct_after_last_panel_moves_only":
            last["coulomb"]["median_err_pct_worst_carriage"],
        "coulomb_within_10pct": bool(last["coulomb"]["median_err_pct_worst_carriage"] <= 10.0),
        "world_draws": worlds, "wall_s": time.perf_counter() - t0,
    }


@cli_main("friction_id.py")
def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="PATH", type=output_file,
                        help="write results as JSON to PATH")
    parser.add_argument("--fast", action="store_true", help="2 worlds, 2 panels")
    parser.add_argument("--worlds", type=int, default=WORLDS, help="number of worlds")
    args = parser.parse_args(argv)
    fast = is_fast(args.fast)
    n_worlds, panels = (2, 2) if fast else (max(1, args.worlds), PANELS)
    results = run(n_worlds, panels)
    print(f"## Friction identification, {n_worlds} worlds, after 1-{panels} panels\n")
    print(markdown_table(
        results["rows"],
        ["data", "panels", "parameter", "median_err_pct_worst_carriage", "median_err_pct",
         "p90_err_pct", "within_2sd_pct", "internal_err_median_N"],
        ["data", "panels", "parameter", "|error| median over worlds, worst carriage [%]",
         "median |error| [%]", "p90 |error| [%]", "true within ±2 std [%]",
         "|nᵀf read − true| median [N]"]))
    t = results["update_us"]
    print(f"\nupdate() inside the running loop: median {t['median']:.2f} µs, "
          f"p99.9 {t['p99_9']:.2f} µs, max {t['max']:.1f} µs over {t['steps']} steps")
    r = results["update_replay_us"]
    print(f"update() replayed in a tight loop: median {r['median']:.2f} µs, p99.9 "
          f"{r['p99_9']:.2f} µs, max {r['max']:.1f} µs; steps closing a window: median "
          f"{r['window_close_median']:.2f} µs, p99.9 {r['window_close_p99_9']:.2f} µs; "
          f"estimate (solve) {r['estimate_solve_us']:.0f} µs")
    print(f"update() thread CPU time (no preemption): median {r['cpu_median']:.2f} µs, "
          f"p99.9 {r['cpu_p99_9']:.2f} µs, max {r['cpu_max']:.1f} µs")
    out = Path(args.json or (FAST_JSON if fast else DEFAULT_JSON))
    write_json(out, results)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
