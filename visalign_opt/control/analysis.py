"""Loop-margin measurements of the QP controller's task loop on the simulated stage.

The frictionless plant (limb compliance kept) holds home while the reference is a small step
off in x. Friction off and a 1 nm step keep the loop linear (no force limit or allocation
constraint is touched), so the envelope of the error grows or decays by a fixed factor per
control period: < 1 is a stable loop, 1 the stability boundary. ``benchmarks/loop_margin.py``
tabulates these figures per bandwidth next to the look-and-move results.

The simulator is imported inside :func:`hold_step_error`, so importing this module stays light.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np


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
    from ..params import PlantParams
    from ..pose import Pose2D
    from ..sim.plant import StagePlant
    from ..stage import paper_stage
    from .controllers import RedundantQPController
    from .reference import HoldReference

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


__all__ = ["envelope_growth", "growth_per_step", "hold_step_error"]
