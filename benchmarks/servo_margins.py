"""Margins and error decay of the discrete servo design's default tuning on a plant family.

What it measures (all on the sampled linear models of :mod:`visalign_opt.control.servo`,
except section 5):

1. Nominal plant, per task axis (x, y, φ), with the design made for a computation delay of
   1 period (the issue's target: phase margin ≥ 40°, gain margin ≥ 6 dB) and of 0 periods:
   gain margin, phase margin (worst over all crossings, loop broken at the plant input),
   gain-reduction margin, crossover, closed-loop error decay per period and per ms (spectral
   radius ρ and ρ^(1 ms/dt)), and the force one encoder count of noise can cause at high
   frequency.
2. The family: limb stiffness 10, 15, 20, 30, 40 N/µm; platform and carriage masses ×0.7 and
   ×1.3 (alone and together) at 20 N/µm; their corners at 10 and 40 N/µm; delay 0 and 1
   (the design knows its delay). Per member and axis: GM, PM, decay per ms (target ≤ 0.9 on
   every member). Then the worst case per axis and delay.
3. Robustness to a wrong delay assumption: the delay-1 design on delay-0 plants and back.
4. The same procedure for a SISO joint axis (the joint-PID baselines), nominal and worst
   case over the family.
5. Model against simulator: the law on the frictionless ``StagePlant`` after a 1 nm task
   step, forces by the pseudo-inverse, one period of delay in the loop: envelope decay per
   ms measured against the model's ρ, at 10, 20 and 40 N/µm.
6. The control period: the best worst-case decay the same offline search reached at 1, 0.5
   and 0.25 ms (stored tunings, re-evaluated here), and the cost of the compiled law.
7. The limb damping assumption (ζ = 0.05 nominal; the family above keeps it): the family's
   worst decay again with the limb damping ratio at 0.025, 0.02 and 0.01, for the default
   tuning and for the alternative tuned for low damping (``LOW_DAMPING_TUNING``).

Run ``python benchmarks/servo_margins.py [--json PATH] [--fast]``; writes
``results/servo_margins.json`` by default. ``--fast`` (or VISALIGN_FAST=1) uses a coarser
frequency grid and skips the 40 N/µm simulator run and the 0.5 ms study.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.control.servo import (
    DEFAULT_DT,
    DEFAULT_TUNING,
    design_joint_servo,
    design_servo,
    servo_step,
    task_axis_plants,
)
from visalign_opt.control.servo.design import LOW_DAMPING_TUNING, PERIOD_STUDY
from visalign_opt.control.servo.harness import plant_step_decay
from visalign_opt.control.servo.margins import (
    PlantVariant,
    decay,
    evaluate_family,
    margins,
    noise_force_per_count,
    plant_family,
)
from visalign_opt.params import PlantParams
from visalign_opt.stage import paper_stage

DEFAULT_JSON = "results/servo_margins.json"


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float | np.floating):
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        return f"{v:.4g}"
    return str(v)


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str],
                   headers: Sequence[str]) -> str:
    """Rows (dicts) as a Markdown table of ``columns`` under ``headers``."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(_fmt(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def _finite(obj: Any) -> Any:
    """JSON-safe copy: inf/nan as strings, numpy scalars as Python numbers."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else str(float(obj))
    return obj


def nominal_rows(stage: Any, params: PlantParams, dt: float, n_grid: int) -> list[dict]:
    """Section 1: per delay and axis, margins and decay on the nominal plant."""
    rows = []
    for delay in (1, 0):
        design = design_servo(stage, params, dt, delay=delay)
        noise = noise_force_per_count(design, stage, params.encoder_resolution)
        for ax, force in zip(design.axes, noise, strict=True):
            m = margins(ax.coef, ax.model, n_grid=n_grid)
            kp, kd, ki = ax.gains
            rows.append({
                "delay": delay, "axis": ax.name, "gm_db": m.gain_margin_db,
                "pm_deg": m.phase_margin_deg, "gain_reduction_db": m.gain_reduction_db,
                "crossover_hz": m.pm_frequency_hz, "gm_frequency_hz": m.gm_frequency_hz,
                "decay_per_period": m.decay_per_period, "decay_per_ms": m.decay_per_ms,
                "noise_force_per_count_n": float(force),
                "kp": kp, "kd": kd, "ki": ki,
            })
    return rows


def family_pivot(rows: list[dict]) -> list[dict]:
    """One row per family member with "GM / PM / decay" per axis."""
    out: dict[str, dict] = {}
    for r in rows:
        key = r["variant"]
        row = out.setdefault(key, {"variant": key})
        row[r["axis"]] = (f"{_fmt(r['gm_db'])} dB / {_fmt(r['pm_deg'])}° / "
                          f"{r['decay_per_ms']:.4f}")
        row["ok"] = row.get("ok", True) and r["decay_per_ms"] <= 0.9 and r["stable"]
    return list(out.values())


def worst_rows(rows: list[dict]) -> list[dict]:
    """Worst case per (delay, axis): min GM, min PM, max decay per ms, and where."""
    out = []
    keys = sorted({(r["delay"], r["axis"]) for r in rows}, key=lambda k: (-k[0], k[1]))
    for delay, axis in keys:
        mine = [r for r in rows if r["delay"] == delay and r["axis"] == axis]
        gm = min(mine, key=lambda r: r["gm_db"])
        pm = min(mine, key=lambda r: r["pm_deg"])
        dec = max(mine, key=lambda r: r["decay_per_ms"])
        out.append({"delay": delay, "axis": axis, "members": len(mine),
                    "min_gm_db": gm["gm_db"], "min_gm_at": gm["variant"],
                    "min_pm_deg": pm["pm_deg"], "min_pm_at": pm["variant"],
                    "max_decay_per_ms": dec["decay_per_ms"], "max_decay_at": dec["variant"],
                    "all_stable": all(r["stable"] for r in mine)})
    return out


def simulator_rows(stage: Any, params: PlantParams, dt: float, fast: bool) -> list[dict]:
    """Section 5: StagePlant envelope decay against the model's."""
    design = design_servo(stage, params, dt, delay=1)
    rows = []
    for k in (10e6, 20e6) if fast else (10e6, 20e6, 40e6):
        plant = PlantVariant(stiffness=k).params(params)
        for axis in (0, 2):
            res = plant_step_decay(design, stage, plant, axis=axis, duration=0.12)
            rows.append({"stiffness_n_per_um": k / 1e6, "axis": res.axis,
                         "measured_per_ms": res.measured_per_ms,
                         "model_rho_per_ms": res.model_rho_per_ms,
                         "model_fit_per_ms": res.model_fit_per_ms,
                         "relative_error": res.relative_error,
                         "trajectory_mismatch": res.trajectory_mismatch})
    return rows


def period_rows(stage: Any, params: PlantParams, fast: bool, n_grid: int) -> list[dict]:
    """Section 6: the best tuning found per control period, re-evaluated on the family."""
    rows = []
    for dt, tuning in sorted(PERIOD_STUDY.items(), reverse=True):
        if fast and dt not in (1e-3, DEFAULT_DT):
            continue
        fam = evaluate_family(stage, params, dt, tuning=tuning, n_grid=n_grid)
        nom = [r for r in fam if r["nominal"] and r["delay"] == 1]
        rows.append({"dt_ms": dt * 1e3, "bandwidth_hz": tuning.bandwidth,
                     "nominal_pm_deg": min(r["pm_deg"] for r in nom),
                     "nominal_gm_db": min(r["gm_db"] for r in nom),
                     "worst_decay_per_ms": max(r["decay_per_ms"] for r in fam),
                     "all_stable": all(r["stable"] for r in fam)})
    return rows


def damping_rows(stage: Any, params: PlantParams, dt: float) -> list[dict]:
    """Section 7: worst decay over the family at lower limb damping, per tuning and delay."""
    rows = []
    for name, tuning in (("default", DEFAULT_TUNING), ("low-damping", LOW_DAMPING_TUNING)):
        designs = {d: design_servo(stage, params, dt, delay=d, tuning=tuning) for d in (0, 1)}
        for zeta in (0.05, 0.025, 0.02, 0.01):
            row: dict[str, Any] = {"tuning": name, "limb_damping_ratio": zeta}
            for var in plant_family(damping_ratio=zeta):
                true = var.params(params)
                design = designs[var.delay]
                for ax, plant in zip(design.axes, task_axis_plants(stage, true, nominal=params)
                                     .axes, strict=True):
                    rho_ms = decay(ax.coef, plant.sampled(dt, var.delay))[1]
                    key = f"worst_decay_per_ms_delay{var.delay}"
                    row[key] = max(row.get(key, 0.0), rho_ms)
            row["all_stable"] = max(row["worst_decay_per_ms_delay0"],
                                    row["worst_decay_per_ms_delay1"]) < 1.0
            rows.append(row)
    return rows


def law_timing(stage: Any, params: PlantParams, repeats: int) -> dict[str, float]:
    """Section 6: wall time of one compiled law step on 3 axes [µs]."""
    design = design_servo(stage, params)
    state = design.initial_state(np.zeros(3))
    y, r, z, out = np.zeros(3), np.full(3, 1e-9), np.zeros(3), np.zeros(3)
    servo_step(design.coef, state, y, r, z, z, True, out)
    batch = []
    clock = time.perf_counter
    for _ in range(repeats):
        t0 = clock()
        for _ in range(1000):
            servo_step(design.coef, state, y, r, z, z, True, out)
        batch.append((clock() - t0) / 1000)
    us = np.array(batch) * 1e6
    return {"median_us": float(np.median(us)), "p90_us": float(np.percentile(us, 90)),
            "batches_of_1000": repeats}


def run(fast: bool = False) -> dict[str, Any]:
    """Compute every section; return the results (JSON-ready after :func:`_finite`)."""
    stage, params = paper_stage(), PlantParams()
    dt, n_grid = DEFAULT_DT, (1500 if fast else 4000)
    fam = evaluate_family(stage, params, dt, n_grid=n_grid)
    swapped = []
    for d_plant, d_design in ((0, 1), (1, 0)):
        variants = [v for v in plant_family(delays=(d_plant,))]
        swapped += evaluate_family(stage, params, dt, variants=variants,
                                   design_delay=d_design, n_grid=n_grid)
    joint = evaluate_family(stage, params, dt, kind="joint", n_grid=n_grid)
    return {
        "dt_s": dt, "tuning": {k: getattr(DEFAULT_TUNING, k)
                               for k in DEFAULT_TUNING.__dataclass_fields__},
        "nominal": nominal_rows(stage, params, dt, n_grid),
        "family": fam, "family_worst": worst_rows(fam),
        "wrong_delay_worst": worst_rows(swapped),
        "joint_nominal": [r for r in joint if r["nominal"]],
        "joint_worst": worst_rows(joint),
        "simulator": simulator_rows(stage, params, dt, fast),
        "control_period": period_rows(stage, params, fast, n_grid),
        "law_timing": law_timing(stage, params, 20 if fast else 200),
        "limb_damping": damping_rows(stage, params, dt),
        "joint_design_mass_kg": float(design_joint_servo(stage, params).nominal_mass[0]),
        "fast": fast,
    }


def _print(results: dict[str, Any]) -> None:
    t = DEFAULT_TUNING
    print(f"## Servo design: dt = {results['dt_s'] * 1e3:g} ms, default tuning "
          f"(dominant poles {t.bandwidth:g} Hz, ζ {t.damping:g}; observer ×{t.observer:g}; "
          f"filter ×{t.filter_pole:g})\n")
    print("### 1. Nominal plant\n")
    print(markdown_table(results["nominal"],
                         ["delay", "axis", "gm_db", "pm_deg", "gain_reduction_db",
                          "crossover_hz", "decay_per_period", "decay_per_ms",
                          "noise_force_per_count_n"],
                         ["delay", "axis", "GM [dB]", "PM [°]", "gain reduction [dB]",
                          "crossover [Hz]", "decay / period", "decay / ms",
                          "force per encoder count [N]"]))
    print("\n### 2. Plant family (GM / PM / decay per ms; design knows its delay)\n")
    print(markdown_table(family_pivot(results["family"]), ["variant", "x", "y", "phi", "ok"],
                         ["member", "x", "y", "φ", "decay ≤ 0.9/ms"]))
    print("\nWorst case over the family:\n")
    cols = ["delay", "axis", "members", "min_gm_db", "min_gm_at", "min_pm_deg", "min_pm_at",
            "max_decay_per_ms", "max_decay_at", "all_stable"]
    heads = ["delay", "axis", "members", "min GM [dB]", "at", "min PM [°]", "at",
             "max decay / ms", "at", "all stable"]
    print(markdown_table(results["family_worst"], cols, heads))
    print("\n### 3. Wrong delay assumption (plant delay shown; the design assumes the other)\n")
    print(markdown_table(results["wrong_delay_worst"], cols, heads))
    print("\n### 4. SISO joint axis (joint-PID baselines; joint U, "
          f"m_j = {results['joint_design_mass_kg']:.3g} kg)\n")
    print(markdown_table(results["joint_nominal"],
                         ["delay", "gm_db", "pm_deg", "decay_per_ms"],
                         ["delay", "GM [dB]", "PM [°]", "decay / ms"]))
    print()
    print(markdown_table(results["joint_worst"], cols, heads))
    print("\n### 5. Model against StagePlant (frictionless, 1 nm step, delay 1)\n")
    print(markdown_table(results["simulator"],
                         ["stiffness_n_per_um", "axis", "measured_per_ms", "model_rho_per_ms",
                          "relative_error", "trajectory_mismatch"],
                         ["k [N/µm]", "axis", "measured decay / ms", "model ρ / ms",
                          "relative difference", "max trajectory difference / step"]))
    print("\n### 6. Control period (best tuning the same search found per period)\n")
    print(markdown_table(results["control_period"],
                         ["dt_ms", "bandwidth_hz", "nominal_pm_deg", "nominal_gm_db",
                          "worst_decay_per_ms", "all_stable"],
                         ["dt [ms]", "dominant poles [Hz]", "nominal PM [°]",
                          "nominal GM [dB]", "worst decay / ms over the family",
                          "all stable"]))
    print("\n### 7. Limb damping assumption (family worst decay per ms, all axes)\n")
    print(markdown_table(results["limb_damping"],
                         ["tuning", "limb_damping_ratio", "worst_decay_per_ms_delay1",
                          "worst_decay_per_ms_delay0", "all_stable"],
                         ["tuning", "limb ζ", "delay 1", "delay 0", "all stable"]))
    lt = results["law_timing"]
    print(f"\ncompiled law, 3 axes: {lt['median_us']:.3f} µs per step (median over "
          f"{lt['batches_of_1000']} batches of 1000; p90 {lt['p90_us']:.3f} µs)")


@cli_main("servo_margins.py")
def main(argv: Sequence[str] | None = None) -> int:
    """Print the Markdown tables and write JSON (default ``results/servo_margins.json``)."""
    args = parse_args("Discrete-time servo design: margins and error decay on the plant "
                      "family, model vs simulator, control-period study.", argv,
                      default_json=DEFAULT_JSON)
    results = run(args.fast)
    _print(results)
    out = Path(args.json or DEFAULT_JSON)  # checked writable before the run
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"machine": {"python": platform.python_version(),
                           "machine": platform.machine(), "cpus": os.cpu_count()},
               **_finite(results)}
    out.write_text(json.dumps(payload, indent=2, ensure_ascii=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
