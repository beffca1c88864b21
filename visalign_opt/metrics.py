"""Metrics of one alignment run and their summary over a Monte-Carlo sweep.

:func:`metrics` turns an :class:`~visalign_opt.loop.AlignmentResult` into one flat JSON row
(SI units, with µm/µrad copies for reports); :func:`summarise` reduces a sweep's rows to
per-controller success rates and percentiles. The set-up layer's runs
(:func:`~visalign_opt.scenarios.run_scenario`, the sweep's unit of work
:func:`~visalign_opt.scenarios.sweep_task`) sit above this module: it reads a set-up and knows
the recipes' names, nothing more.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ._validate import finite
from .exceptions import ParameterError
from .loop import AlignmentResult
from .setup.build import Setup
from .setup.recipes import CONTROLLERS


def metrics(result: AlignmentResult, setup: Setup) -> dict[str, Any]:
    """The comparison metrics of one run (SI units, with µm/µrad copies for reports).

    Raises:
        ParameterError: ``result`` is not an AlignmentResult or ``setup`` not a Setup, or the
            run has no true misalignment (a rig that does not know it).
    """
    if not isinstance(result, AlignmentResult):
        raise ParameterError(f"result must be an AlignmentResult, got {type(result).__name__}",
                             name="result")
    if not isinstance(setup, Setup):
        raise ParameterError(f"setup must be a Setup, got {type(setup).__name__}", name="setup")
    traces = result.traces()
    final = result.final_true
    if final is None:
        raise ParameterError("metrics need the true misalignment, which this run's rig did not "
                             "know (real cameras)", name="result")
    out: dict[str, Any] = {
        "success": bool(result.success), "reason": str(result.reason), "cycles": result.n_moves,
        # the true residual the user is left with: after the hold, measured by a final look
        "true_within_tolerance": bool(result.success and result.tolerance.contains(final)),
        "held": bool(result.held),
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
        qp_times = traces.qp_time[traces.qp_time > 0]  # 0: no QP in that step
        if qp_times.size:
            out["qp_median_us"] = float(np.median(qp_times) * 1e6)
    if result.hold is not None and result.hold.t.size:
        f_hold = result.hold.internal_force
        out["hold_final_internal_N"] = float(f_hold[-1])
        out["hold_peak_internal_N"] = float(np.max(np.abs(f_hold)))
        drift = result.hold.pose[-1] - result.hold.pose[0]
        out["hold_drift_um"] = float(math.hypot(drift[0], drift[1]) * 1e6)
        out["hold_drift_urad"] = float(abs(drift[2]) * 1e6)
        # the worst true misalignment during the hold (a process force acts on)
        goal = setup.scene.target_pose
        off = result.hold.pose - np.array([goal.x, goal.y, goal.phi])
        out["hold_peak_error_um"] = float(np.max(np.hypot(off[:, 0], off[:, 1])) * 1e6)
        out["hold_peak_error_urad"] = float(np.max(np.abs(off[:, 2])) * 1e6)
    return out


def _abs_percentile(values: list[Any], q: float) -> float | None:
    """``q``-th percentile of ``|v|`` over the values that exist (None if none)."""
    present = [abs(v) for v in values if v is not None]
    return float(np.percentile(present, q)) if present else None


def summarise(rows: list[dict[str, Any]], *,
              controllers: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Per-controller summary of Monte-Carlo rows.

    Per controller: success rate, the share whose true residual after the hold is within the
    tolerance, the share aligned in one move, tact-time percentiles of the successful runs,
    the 90th and 99th percentiles of ``|nᵀf|`` after the post-alignment hold and the 99th of the
    platform's drift during it, in x-y and in rotation (aligned runs only). A figure with no
    run to take it from (no successful run, no hold) is None, not NaN.

    Args:
        rows: metric rows, each with its ``controller``.
        controllers: the controllers to summarise, in this order (default the recipes of
            :data:`~visalign_opt.scenarios.CONTROLLERS`; rows of others are skipped).

    Raises:
        ParameterError: ``rows`` is not a list of metric rows (dicts with ``controller``,
            ``success``, ``tact_s`` and ``cycles``; ``tact_s`` finite when ``success``), or
            ``controllers`` not a sequence of names.
    """
    names = _controller_names(controllers)
    _check_rows(rows, names)
    out = []
    for name in names:
        mine = [r for r in rows if r.get("controller") == name]
        if not mine:
            continue
        ok = [r for r in mine if r["success"]]
        tact = np.array([r["tact_s"] for r in ok])

        def pct(q: float, tact: np.ndarray = tact) -> float | None:
            return float(np.percentile(tact, q)) if tact.size else None

        out.append({
            "controller": name, "runs": len(mine), "success_rate": len(ok) / len(mine),
            "true_success_rate": sum(bool(r.get("true_within_tolerance")) for r in mine)
            / len(mine),
            "tact_p50_s": pct(50), "tact_p90_s": pct(90), "tact_p99_s": pct(99),
            "moves_mean": float(np.mean([r["cycles"] for r in mine])),
            "one_move_rate": sum(r["success"] and r["cycles"] == 1 for r in mine) / len(mine),
            "hold_internal_abs_p90_N": _abs_percentile(
                [r.get("hold_final_internal_N") for r in mine], 90),
            "hold_internal_abs_p99_N": _abs_percentile(
                [r.get("hold_final_internal_N") for r in mine], 99),
            "hold_drift_p99_um": _abs_percentile([r.get("hold_drift_um") for r in mine], 99),
            "hold_drift_p99_urad": _abs_percentile([r.get("hold_drift_urad") for r in mine],
                                                   99),
        })
    return out


def _controller_names(controllers: Any) -> tuple[str, ...]:
    if controllers is None:
        return tuple(CONTROLLERS)
    if isinstance(controllers, str) or not isinstance(controllers, Sequence) \
            or not all(isinstance(c, str) for c in controllers):
        raise ParameterError(f"controllers must be a sequence of names, got {controllers!r:.60}",
                             name="controllers")
    return tuple(controllers)


def _check_rows(rows: Any, names: tuple[str, ...]) -> None:
    if not isinstance(rows, list | tuple):
        raise ParameterError(f"rows must be a list of dicts, got {type(rows).__name__}",
                             name="rows")
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ParameterError(f"rows[{i}] must be a dict, got {type(row).__name__}",
                                 name="rows")
        if row.get("controller") not in names:
            continue  # other controllers' rows are not summarised
        missing = [k for k in ("success", "tact_s", "cycles") if k not in row]
        if missing:
            raise ParameterError(f"rows[{i}] lacks {missing}", name="rows")
        if not isinstance(row["success"], bool):
            raise ParameterError(f"rows[{i}]['success'] must be a bool, got {row['success']!r}",
                                 name="rows")
        finite(row["cycles"], f"rows[{i}]['cycles']")
        if row["success"]:
            finite(row["tact_s"], f"rows[{i}]['tact_s']")
        hold = row.get("hold_final_internal_N")
        if hold is not None:
            finite(hold, f"rows[{i}]['hold_final_internal_N']")


__all__ = ["metrics", "summarise"]
