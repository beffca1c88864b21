"""The one simulation loop: a controller through one reference, with every period recorded.

:func:`track` runs a controller on a plant through one reference and records the traces (the
look-and-move loop, benchmarks, experiments and tests all use it); :func:`run_from_rest` and
:func:`hold_pose` are its two common uses.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .._validate import as_instance, finite, flag, in_range
from ..control.reference import HoldReference, Reference, as_reference
from ..exceptions import ParameterError
from ..pose import Pose2D
from .protocols import Controller, Plant
from .results import RunSummary, Traces, TrackResult

#: longest control period a simulation loop accepts [s]
MAX_PERIOD = 1e-2
#: longest simulated wait (timeout, hold, run) a loop accepts [s]
MAX_WAIT = 3600.0


def track(plant: Plant, controller: Controller, reference: Reference, *, dt: float,
          timeout: float, stop_when_done: bool = True, settle_tolerance: float | None = None,
          relief: bool | None = None, on_step: Callable[[int], None] | None = None
          ) -> TrackResult:
    """Run ``controller`` on ``plant`` through one ``reference`` and record every period.

    Args:
        plant: the stage.
        controller: the servo; it is reset to ``reference`` at the plant's current time.
        reference: what to follow.
        dt: control period [s].
        timeout: time allowed after the reference's end [s]; the run stops then.
        stop_when_done: stop as soon as the reference is over and the controller reports
            ``finished``; False runs the whole ``duration + timeout``.
        settle_tolerance: passed to ``controller.reset`` (coarse settling of a long move) [m].
        relief: passed to ``controller.reset`` (internal-force relief at the move's end).
        on_step: called with the period's index after each controller step (for probes).

    Returns:
        :class:`TrackResult`: settled, the traces (with the wall time of every controller
        step), motion and settling time [s], and when the controller first reported finished.

    Raises:
        ParameterError: ``dt`` not in (0, 10 ms] or ``timeout`` not in [0, 3600] s.
    """
    as_instance(plant, Plant, "plant")
    as_instance(controller, Controller, "controller")
    as_reference(reference)
    dt = in_range(dt, "dt", 0.0, MAX_PERIOD, lo_open=True)
    timeout = in_range(timeout, "timeout", 0.0, MAX_WAIT)
    stop_when_done = flag(stop_when_done, "stop_when_done")
    state = plant.state
    t_start = state.t
    controller.reset(reference, state.encoders, t=t_start, settle_tolerance=settle_tolerance,
                     relief=relief)
    n_max = int(np.ceil((reference.duration + timeout) / dt)) + 1
    rows: list[tuple] = []  # one per period, in the order of _ROW
    settled, finished_at = False, None
    clock = time.perf_counter
    for k in range(n_max):
        t = state.t
        if t - t_start >= reference.duration and controller.finished(t):
            settled = True
            if finished_at is None:
                finished_at = t - t_start
            if stop_when_done:
                break
        t0 = clock()
        u = controller.step(t, state.encoders)
        step_time = clock() - t0
        if on_step is not None:
            on_step(k)
        state = plant.step(u, dt)
        pose, allocation = state.pose, controller.last_allocation
        rows.append((state.t, (pose.x, pose.y, pose.phi), state.encoders,
                     reference.sample(state.t - t_start).q, state.u_applied, state.limb_forces,
                     state.internal_force, 0.0 if allocation is None else allocation.solve_time,
                     step_time))
        if controller.fault is not None:  # the controller has put the stage in its safe stop
            break
    traces = _traces(rows)
    elapsed = plant.state.t - t_start
    motion = min(reference.duration, elapsed)
    return TrackResult(settled, traces, motion, elapsed - motion, finished_at)


#: the fields of :class:`Traces` in the order of a period's row in :func:`track`
_ROW = ("t", "pose", "encoders", "q_ref", "u", "limb_forces", "internal_force", "qp_time",
        "step_time")


def _traces(rows: list[tuple]) -> Traces:
    """The :class:`Traces` of :func:`track`'s per-period rows (each in the order of _ROW)."""
    columns = list(zip(*rows, strict=True)) or [()] * len(_ROW)
    return Traces(**{name: np.asarray(column, dtype=float)
                     for name, column in zip(_ROW, columns, strict=True)})


def run_from_rest(plant: Any, controller: Controller, reference: Reference, t_end: float, *,
                  dt: float | None = None, hold_from: float | None = None,
                  on_step: Callable[[int], None] | None = None) -> RunSummary:
    """Reset the simulated ``plant``, run ``controller`` on ``reference`` until ``t_end`` [s].

    Args:
        plant: a simulated stage with ``reset()`` (its true carriages and stop flags are read).
        controller: the servo under test.
        reference: what it follows, from t = 0.
        t_end: simulated time [s].
        dt: control period [s]; default the controller's ``dt``.
        hold_from: start of the hold for the peak internal force [s] (default: the reference's
            end).
        on_step: see :func:`track`.

    Returns:
        :class:`RunSummary` of the run, with the full :class:`TrackResult`.
    """
    t_end = in_range(t_end, "t_end", 0.0, MAX_WAIT)
    as_instance(plant, Plant, "plant")
    as_instance(controller, Controller, "controller")
    as_reference(reference)
    hold_from = None if hold_from is None else finite(hold_from, "hold_from")
    dt = controller.dt if dt is None else dt
    plant.reset()
    run = track(plant, controller, reference, dt=dt,
                timeout=max(t_end - reference.duration, 0.0), stop_when_done=False,
                on_step=on_step)
    tr, state = run.traces, plant.state
    hold_from = reference.duration if hold_from is None else hold_from
    held = np.abs(tr.internal_force[tr.t - dt >= hold_from - 1e-12])
    goal = reference.sample(t_end).pose
    error = np.array([state.pose.x - goal.x, state.pose.y - goal.y, state.pose.phi - goal.phi])
    return RunSummary(float(state.internal_force), float(held.max()) if held.size else 0.0,
                      run.finished_at, error, bool(np.any(state.stop_hit)),
                      float(np.max(np.abs(tr.encoders))) if tr.t.size else 0.0, run)


def hold_pose(plant: Plant, controller: Controller, pose: Pose2D, *, dt: float,
              duration: float) -> Traces:
    """Hold ``pose`` for ``duration`` [s], with the controller's internal-force relief."""
    as_instance(controller, Controller, "controller")
    if not isinstance(pose, Pose2D):
        raise ParameterError(f"pose must be a Pose2D, got {pose!r}", name="pose")
    duration = in_range(duration, "duration", 0.0, MAX_WAIT)
    reference = HoldReference(controller.stage, pose)
    return track(plant, controller, reference, dt=dt, timeout=duration, stop_when_done=False,
                 relief=True).traces


__all__ = ["MAX_PERIOD", "MAX_WAIT", "hold_pose", "run_from_rest", "track"]
