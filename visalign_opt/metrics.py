"""Metrics of one alignment run and their summary over a Monte-Carlo sweep.

:func:`metrics` turns an :class:`~visalign_opt.loop.AlignmentResult` into one flat JSON row
(SI units, with µm/µrad copies for reports); :func:`sweep_task` is the picklable unit of work
of a sweep; :func:`summarise` reduces rows to per-controller success rates and percentiles.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .loop import AlignmentResult
from .scenarios import CONTROLLERS, Scenario, Setup, run_scenario


def metrics(result: AlignmentResult, setup: Setup) -> dict[str, Any]:
    """The comparison metrics of one run (SI units, with µm/µrad copies for reports)."""
    traces = result.traces()
    final = result.final_true
    out: dict[str, Any] = {
        "success": bool(result.success), "reason": str(result.reason), "cycles": result.n_moves,
        "true_within_tolerance": bool(result.success and result.tolerance.contains(final)),
        "tact_s": result.tact["total"], **{f"tact_{k}_s": v for k, v in result.tact.items()
                                           if k != "total"},
        "residual_x_um": final.x * 1e6, "residual_y_um": final.y * 1e6,
        "residual_phi_urad": final.phi * 1e6,
        "residual_xy_um": math.hypot(final.x, final.y) * 1e6,
    }
    if traces is not None and traces.t.size:
        f_int = traces.internal_force
        out.update(
            peak_internal_N=float(np.max(np.abs(f_int))),
            rms_internal_N=float(np.sqrt(np.mean(f_int**2))),
            final_internal_N=float(f_int[-1]),
            peak_motor_N=float(np.max(np.abs(traces.u))),
            stroke_margin_um=float((setup.stage.stroke - np.max(np.abs(traces.encoders))) * 1e6),
        )
        qp_times = traces.qp_time[np.isfinite(traces.qp_time)]
        if qp_times.size:
            out["qp_median_us"] = float(np.median(qp_times) * 1e6)
    if result.hold is not None and result.hold.t.size:
        f_hold = result.hold.internal_force
        out["hold_final_internal_N"] = float(f_hold[-1])
        out["hold_peak_internal_N"] = float(np.max(np.abs(f_hold)))
        drift = result.hold.pose[-1] - result.hold.pose[0]
        out["hold_drift_um"] = float(math.hypot(drift[0], drift[1]) * 1e6)
    return out


def sweep_task(item: tuple[dict[str, Any], str]) -> dict[str, Any]:
    """One Monte-Carlo task (picklable): ``(scenario.to_dict(), controller)`` → metrics row."""
    scenario_dict, controller = item
    scenario = Scenario(**scenario_dict)
    _, m = run_scenario(scenario, controller)
    return {"scenario": scenario.name, "controller": controller, **m}


def _p90_abs(values: list[Any]) -> float:
    """90th percentile of |v| over the values that exist (NaN if none)."""
    present = [abs(v) for v in values if v is not None]
    return float(np.percentile(present, 90)) if present else float("nan")


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per-controller summary of Monte-Carlo rows.

    Per controller: success rate, tact-time percentiles of the successful runs, and the 90th
    percentile of |nᵀf| after the post-alignment hold (aligned runs only).
    """
    out = []
    for name in CONTROLLERS:
        mine = [r for r in rows if r.get("controller") == name]
        if not mine:
            continue
        ok = [r for r in mine if r["success"]]
        tact = np.array([r["tact_s"] for r in ok]) if ok else np.array([np.nan])
        out.append({
            "controller": name, "runs": len(mine), "success_rate": len(ok) / len(mine),
            "true_success_rate": sum(bool(r.get("true_within_tolerance")) for r in mine)
            / len(mine),
            "tact_p50_s": float(np.percentile(tact, 50)),
            "tact_p90_s": float(np.percentile(tact, 90)),
            "tact_p99_s": float(np.percentile(tact, 99)),
            "moves_mean": float(np.mean([r["cycles"] for r in mine])),
            "hold_internal_abs_p90_N": _p90_abs([r.get("hold_final_internal_N") for r in mine]),
        })
    return out


__all__ = ["metrics", "summarise", "sweep_task"]
