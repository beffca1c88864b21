"""What an alignment run leaves behind: the tolerance it met, per-move traces, cycles, result.

:class:`AlignmentResult` keeps everything :func:`~visalign_opt.loop.align` saw and did: per
cycle the images, detections, measured and true misalignment, target, trajectory and traces,
and a tact-time breakdown; after alignment the hold's traces and the final look.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validate import indices, positive
from ..exceptions import ParameterError
from ..pose import Pose2D, as_pose

#: how a look turns mark centres into a correction: ``"rigid"``, the exact rigid move about the
#: platform's rotation centre (:func:`~visalign_opt.stage.misalignment`); ``"paper"``, the
#: paper's eqs. 1-5 (translation of the marks' midpoint, rotation about it; two marks)
FITS = ("rigid", "paper")

if TYPE_CHECKING:
    from ..control.reference import Reference
    from ..vision.result import MarkDetection


class Reason(str, Enum):
    """Why :func:`~visalign_opt.loop.align` stopped (the JSON value is the string)."""

    ALIGNED = "aligned"
    MAX_CYCLES = "max_cycles"
    LOST_MARKS = "lost_marks"
    STROKE = "stroke"
    PLAN_INFEASIBLE = "plan_infeasible"
    FAULT = "fault"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Tolerance:
    """Alignment tolerance ``|Δx|``, ``|Δy|`` ≤ ``xy`` [m], ``|Δφ|`` ≤ ``phi`` [rad], guard-banded.

    A measured misalignment is accepted only inside the tolerance less the measurement
    uncertainty (``uncertainty_xy`` [m], ``uncertainty_phi`` [rad]), so that the true one is
    inside the tolerance itself.
    """

    xy: float = 1e-6
    phi: float = 5e-6
    uncertainty_xy: float = 0.0
    uncertainty_phi: float = 0.0

    def __post_init__(self) -> None:
        positive(self.xy, "tolerance.xy")
        positive(self.phi, "tolerance.phi")
        if not (0 <= positive(self.uncertainty_xy, "uncertainty_xy", allow_zero=True) < self.xy
                and 0 <= positive(self.uncertainty_phi, "uncertainty_phi", allow_zero=True)
                < self.phi):
            raise ParameterError("measurement uncertainties must be below the tolerances",
                                 name="uncertainty")

    def met(self, d: Pose2D) -> bool:
        """True when the measured misalignment ``d`` is inside the guard-banded tolerance."""
        as_pose(d, "d")
        xy, phi = self.xy - self.uncertainty_xy, self.phi - self.uncertainty_phi
        return abs(d.x) <= xy and abs(d.y) <= xy and abs(d.phi) <= phi

    def contains(self, d: Pose2D) -> bool:
        """True when a (true) misalignment ``d`` is inside the tolerance itself."""
        as_pose(d, "d")
        return abs(d.x) <= self.xy and abs(d.y) <= self.xy and abs(d.phi) <= self.phi


@dataclass(frozen=True)
class JointTolerance(Tolerance):
    """The paper's kind of tolerance: each active joint's stroke to the correction.

    A misalignment d is within tolerance when ``|qᵢ|`` ≤ ``joint`` for every joint i in ``axes``,
    q = ``stage.inverse(d)`` (the IK of the correction from home, the figures the paper
    prints in Fig. 14; about the pose too, since the moves are small). Its ``xy`` and ``phi``
    are set to the task-space equivalents (``joint``, and the rotation whose largest judged
    stroke is ``joint``: 2·``joint``/h on the paper's stage), for reports only.

    Attributes:
        joint: the largest joint stroke left [m].
        stage: the nominal stage whose IK turns a correction into strokes.
        axes: the joints judged (default U, V, W: the paper's active ones).
    """

    joint: float = 4e-6
    stage: Any = None
    axes: tuple[int, ...] = (0, 1, 2)

    def __post_init__(self) -> None:
        from ..stage import Stage

        positive(self.joint, "tolerance.joint")
        if not isinstance(self.stage, Stage):
            raise ParameterError(f"stage must be a Stage, got {type(self.stage).__name__}",
                                 name="stage")
        axes = indices(self.axes, "axes", self.stage.n_limbs)
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "xy", float(self.joint))
        lever = float(np.max(np.abs(self.stage.jacobian(Pose2D())[list(axes), 2])))
        object.__setattr__(self, "phi", float(self.joint) / lever)
        super().__post_init__()

    def _strokes(self, d: Pose2D) -> np.ndarray:
        return np.abs(self.stage.inverse(d, check=False)[list(self.axes)])

    def met(self, d: Pose2D) -> bool:
        """True when every judged joint's stroke to ``d`` is within ``joint``."""
        return bool(np.all(self._strokes(d) <= self.joint))

    def contains(self, d: Pose2D) -> bool:
        """The same test (this tolerance has no guard band)."""
        return self.met(d)


@dataclass
class Traces:
    """Signals of one move, sampled every control period; arrays of N rows.

    Attributes:
        t: plant time after each control step [s], (N,): stage time only; the looks'
            capture, vision and planning time is not on this clock.
        pose: true platform pose (x, y, φ) [m, m, rad], (N, 3).
        encoders: encoder readings (U, V, W, X) [m], (N, 4).
        q_ref: reference joint positions [m], (N, 4).
        u: motor forces applied [N], (N, 4).
        limb_forces: limb forces [N], (N, 4).
        internal_force: nᵀf [N], (N,).
        qp_time: the allocation QP's solve time per step [s], (N,); 0 for controllers
            without one.
        step_time: wall time of each ``controller.step`` call inside the loop [s], (N,).
    """

    t: np.ndarray
    pose: np.ndarray
    encoders: np.ndarray
    q_ref: np.ndarray
    u: np.ndarray
    limb_forces: np.ndarray
    internal_force: np.ndarray
    qp_time: np.ndarray
    step_time: np.ndarray


@dataclass(frozen=True)
class TrackResult:
    """One run of :func:`~visalign_opt.loop.track`.

    Attributes:
        settled: the controller reported ``finished`` after the reference's end.
        traces: the signals of every period.
        motion: time spent on the reference [s] (its duration, or less if cut short).
        settling: time from the reference's end to the end of the run [s].
        finished_at: time from the start until the controller first reported finished [s],
            or None.
    """

    settled: bool
    traces: Traces
    motion: float
    settling: float
    finished_at: float | None = None


@dataclass(frozen=True)
class RunSummary:
    """What :func:`~visalign_opt.loop.run_from_rest` measured on the simulator.

    Attributes:
        final_internal: true internal force nᵀf at the end [N].
        peak_hold_internal: largest ``|nᵀf|`` from the hold's start on [N].
        finished_at: time the controller first reported finished [s], or None.
        error: true end pose minus the reference's end pose (x, y, φ) [m, m, rad], (3,).
        stop_hit: a carriage touched its end stop.
        max_encoder: largest ``|encoder|`` reading [m] (within a count of the carriage stroke).
        run: the whole run.
    """

    final_internal: float
    peak_hold_internal: float
    finished_at: float | None
    error: np.ndarray
    stop_hit: bool
    max_encoder: float
    run: TrackResult


@dataclass
class Cycle:
    """One look (and, unless aligned, one move).

    Attributes:
        index: 0 for the first look.
        images: the two camera frames.
        detections: the detector's result per camera.
        measured: misalignment measured from the images (the correction to apply).
        true: true misalignment at the same instant (from the scene's ground truth), or
            None where the rig does not know it (real cameras).
        pose_estimate: platform pose from the encoders when the images were taken.
        target: commanded platform pose, or None when aligned or failed.
        q_target: target joint positions [m], (4,), or None.
        trajectory: the planned reference, or None.
        traces: signals of the move, or None.
        timing: tact-time parts of this cycle [s]: capture, vision, planning, motion, settling.
        settled: the controller's ``finished()`` turned true within the settle timeout (a
            controller may itself give up waiting, e.g. after its ``settle_max``).
    """

    index: int
    images: tuple[np.ndarray, ...]
    detections: tuple[MarkDetection, ...]
    measured: Pose2D | None
    true: Pose2D | None
    pose_estimate: Pose2D
    target: Pose2D | None = None
    q_target: np.ndarray | None = None
    trajectory: Reference | None = None
    traces: Traces | None = None
    timing: dict[str, float] = field(default_factory=dict)
    settled: bool = True


@dataclass
class AlignmentResult:
    """Outcome of :func:`align`.

    Attributes:
        success: the measured misalignment met the tolerance.
        reason: ``"aligned"``, ``"max_cycles"``, ``"lost_marks"``, ``"stroke"``,
            ``"plan_infeasible"`` or ``"fault"`` (the controller's safe stop).
        message: human-readable detail for a failure.
        cycles: every look, in order.
        tolerance: the tolerance used.
        controller: the controller's class name.
        hold: traces of the post-alignment hold (``final_hold``), or None.
        final_look: the look taken after the hold (not part of the tact time), or None;
            ``final_true`` and ``final_measured`` report it when present.
    """

    success: bool
    reason: Reason
    message: str
    cycles: list[Cycle]
    tolerance: Tolerance
    controller: str
    hold: Traces | None = None
    final_look: Cycle | None = None

    @property
    def n_moves(self) -> int:
        """Number of look-and-move cycles that moved the stage."""
        return sum(c.traces is not None for c in self.cycles)

    @property
    def final_true(self) -> Pose2D | None:
        """True misalignment the user is left with (after the hold, if any; None: unknown)."""
        return (self.final_look if self.final_look is not None else self.cycles[-1]).true

    @property
    def final_measured(self) -> Pose2D | None:
        """Measured misalignment at the last look (the one after the hold, if any)."""
        return (self.final_look if self.final_look is not None else self.cycles[-1]).measured

    @property
    def held(self) -> bool:
        """The look after the hold still meets the tolerance (True without a hold look)."""
        if self.final_look is None:
            return self.success
        m = self.final_look.measured
        return self.success and m is not None and self.tolerance.met(m)

    @property
    def tact(self) -> dict[str, float]:
        """Tact-time breakdown summed over cycles [s], with ``total``."""
        keys = ("capture", "vision", "planning", "motion", "settling")
        out = {k: float(sum(c.timing.get(k, 0.0) for c in self.cycles)) for k in keys}
        out["total"] = float(sum(out.values()))
        return out

    def traces(self) -> Traces | None:
        """All moves' traces joined in time order (None if the stage never moved)."""
        parts = [c.traces for c in self.cycles if c.traces is not None]
        if not parts:
            return None
        return Traces(*(np.concatenate([getattr(p, f) for p in parts])
                        for f in Traces.__dataclass_fields__))

    def report(self) -> str:
        """A per-cycle text report (µm, µrad, ms); the look after the hold is the ``hold`` row."""
        lines = [f"{'cycle':>5} {'meas dx':>9} {'meas dy':>9} {'meas dφ':>9} "
                 f"{'true dx':>9} {'true dy':>9} {'true dφ':>9}   tact parts [ms]",
                 f"{'':>5} {'[µm]':>9} {'[µm]':>9} {'[µrad]':>9} {'[µm]':>9} {'[µm]':>9} "
                 f"{'[µrad]':>9}"]
        looks = [(f"{c.index:5d}", c) for c in self.cycles]
        if self.final_look is not None:  # after the hold: not part of the tact time
            looks.append(("hold", self.final_look))
        for label, c in looks:
            m = c.measured
            meas = _um_urad(m)
            parts = " ".join(f"{k} {v * 1e3:.1f}" for k, v in c.timing.items())
            lines.append(f"{label:>5} {meas} {_um_urad(c.true)}   {parts}")
        tact = self.tact
        lines.append(f"{'ok' if self.success else 'FAILED'} ({self.reason}) after "
                     f"{self.n_moves} move(s); tact time {tact['total'] * 1e3:.1f} ms "
                     + "(" + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in tact.items()
                                       if k != "total") + ")")
        if self.message:
            lines.append(self.message)
        return "\n".join(lines)


def _um_urad(d: Pose2D | None) -> str:
    """``d`` as three report columns (µm, µm, µrad), dashes when unknown."""
    if d is None:
        return f"{'—':>9} {'—':>9} {'—':>9}"
    return f"{d.x * 1e6:9.3f} {d.y * 1e6:9.3f} {d.phi * 1e6:9.2f}"


__all__ = ["FITS", "AlignmentResult", "Cycle", "JointTolerance", "Reason", "RunSummary",
           "Tolerance", "TrackResult", "Traces"]
