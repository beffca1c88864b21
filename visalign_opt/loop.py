"""Look-and-move visual alignment: capture, detect, misalignment, IK, plan, track, settle, repeat.

:func:`align` runs cycles on a plant (the simulator, or anything with the same ``step``/``state``
interface) and a scene (anything that captures two camera frames for a platform pose) until the
measured misalignment is within tolerance. Everything it saw and did is kept in the
:class:`AlignmentResult`: per cycle the images, detections, measured and true misalignment,
target, trajectory and traces, and a tact-time breakdown.

Tact time is simulated stage time plus measured compute time: capture (frame wait and
read-out, from the scene's frame timing), vision compute (wall time of the detector on this
machine), planning (wall time of the planner), motion (the trajectory's duration) and settling
(from the end of the trajectory until the controller reports it is finished).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validate import positive
from .exceptions import (
    AlignmentFailed,
    MarkNotFound,
    MisalignmentError,
    ParameterError,
    StrokeError,
    TrajectoryInfeasible,
)
from .pose import Pose2D
from .stage import Stage, misalignment


@dataclass(frozen=True)
class Tolerance:
    """Alignment tolerance |Δx|, |Δy| ≤ ``xy`` [m] and |Δφ| ≤ ``phi`` [rad], guard-banded.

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
        xy, phi = self.xy - self.uncertainty_xy, self.phi - self.uncertainty_phi
        return abs(d.x) <= xy and abs(d.y) <= xy and abs(d.phi) <= phi

    def contains(self, d: Pose2D) -> bool:
        """True when a (true) misalignment ``d`` is inside the tolerance itself."""
        return abs(d.x) <= self.xy and abs(d.y) <= self.xy and abs(d.phi) <= self.phi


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
        qp_time: the allocation QP's solve time per step [s], (N,); NaN for controllers
            without one.
    """

    t: np.ndarray
    pose: np.ndarray
    encoders: np.ndarray
    q_ref: np.ndarray
    u: np.ndarray
    limb_forces: np.ndarray
    internal_force: np.ndarray
    qp_time: np.ndarray


@dataclass
class Cycle:
    """One look (and, unless aligned, one move).

    Attributes:
        index: 0 for the first look.
        images: the two camera frames.
        detections: the detector's result per camera.
        measured: misalignment measured from the images (the correction to apply).
        true: true misalignment at the same instant (from the scene's ground truth).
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
    detections: tuple[Any, ...]
    measured: Pose2D | None
    true: Pose2D
    pose_estimate: Pose2D
    target: Pose2D | None = None
    q_target: np.ndarray | None = None
    trajectory: Any = None
    traces: Traces | None = None
    timing: dict[str, float] = field(default_factory=dict)
    settled: bool = True


@dataclass
class AlignmentResult:
    """Outcome of :func:`align`.

    Attributes:
        success: the measured misalignment met the tolerance.
        reason: ``"aligned"``, ``"max_cycles"``, ``"lost_marks"``, ``"stroke"`` or
            ``"plan_infeasible"``.
        message: human-readable detail for a failure.
        cycles: every look, in order.
        tolerance: the tolerance used.
        controller: the controller's class name.
        hold: traces of the post-alignment hold (``final_hold``), or None.
    """

    success: bool
    reason: str
    message: str
    cycles: list[Cycle]
    tolerance: Tolerance
    controller: str
    hold: Traces | None = None

    @property
    def n_moves(self) -> int:
        """Number of look-and-move cycles that moved the stage."""
        return sum(c.traces is not None for c in self.cycles)

    @property
    def final_true(self) -> Pose2D:
        """True misalignment at the last look."""
        return self.cycles[-1].true

    @property
    def final_measured(self) -> Pose2D | None:
        """Measured misalignment at the last look."""
        return self.cycles[-1].measured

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
        """A per-cycle text report (µm, µrad, ms)."""
        lines = [f"{'cycle':>5} {'meas dx':>9} {'meas dy':>9} {'meas dφ':>9} "
                 f"{'true dx':>9} {'true dy':>9} {'true dφ':>9}   tact parts [ms]",
                 f"{'':>5} {'[µm]':>9} {'[µm]':>9} {'[µrad]':>9} {'[µm]':>9} {'[µm]':>9} "
                 f"{'[µrad]':>9}"]
        for c in self.cycles:
            m = c.measured
            meas = (f"{m.x * 1e6:9.3f} {m.y * 1e6:9.3f} {m.phi * 1e6:9.2f}" if m is not None
                    else f"{'—':>9} {'—':>9} {'—':>9}")
            parts = " ".join(f"{k} {v * 1e3:.1f}" for k, v in c.timing.items())
            lines.append(f"{c.index:5d} {meas} {c.true.x * 1e6:9.3f} {c.true.y * 1e6:9.3f} "
                         f"{c.true.phi * 1e6:9.2f}   {parts}")
        tact = self.tact
        lines.append(f"{'ok' if self.success else 'FAILED'} ({self.reason}) after "
                     f"{self.n_moves} move(s); tact time {tact['total'] * 1e3:.1f} ms "
                     + "(" + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in tact.items()
                                       if k != "total") + ")")
        if self.message:
            lines.append(self.message)
        return "\n".join(lines)


#: builds the reference for one move: (stage, p0, p1) -> Reference
PlanFn = Callable[[Stage, Pose2D, Pose2D], Any]


def measure_misalignment(scene: Any, images: tuple[np.ndarray, ...], detector: Callable,
                         pose_estimate: Pose2D) -> tuple[Pose2D, tuple[Any, ...]]:
    """Detect the marks in each camera's frame and fit the correction about the platform centre.

    Returns:
        (correction, detections): the rigid move of the mask marks onto the panel marks
        (about the platform's current centre, ``pose_estimate``'s translation).

    Raises:
        MarkNotFound: a camera's frame does not give both marks.
        MisalignmentError: the marks cannot define a correction.
    """
    detections, mask, panel = [], [], []
    for camera, image in zip(scene.cameras, images, strict=True):
        det = detector(image)
        detections.append(det)
        if not det.ok or det.circle is None or det.cross is None:
            raise MarkNotFound(f"camera at {camera.position}: marks not found ({det.status})",
                               status=det.status, detection=det)
        mask.append(camera.to_stage(det.circle))
        panel.append(camera.to_stage(det.cross))
    correction = misalignment(np.array(panel), np.array(mask),
                              center=(pose_estimate.x, pose_estimate.y))
    assert isinstance(correction, Pose2D)
    return correction, tuple(detections)


def align(
    plant: Any,
    scene: Any,
    controller: Any,
    plan: PlanFn,
    *,
    detector: Callable | None = None,
    estimator: Callable[[np.ndarray], Pose2D] | None = None,
    tolerance: Tolerance | None = None,
    max_cycles: int = 4,
    dt: float = 1e-3,
    settle_timeout: float = 0.5,
    coarse_fraction: float = 0.01,
    final_hold: float = 0.0,
    free_running: bool = False,
    strict: bool = False,
    keep_images: bool = True,
) -> AlignmentResult:
    """Align the mask to the panel by look-and-move cycles.

    Args:
        plant: the stage (``state`` with ``t``, ``pose``, ``encoders``, ... and ``step(u, dt)``).
        scene: the cameras (``cameras``, ``capture(pose) -> Capture``, ``true_misalignment``).
        controller: ``reset(reference, encoders, t)``, ``step(t, encoders) -> u``,
            ``finished(t) -> bool``.
        plan: ``plan(stage, p0, p1) -> Reference`` for each move (the planner or a quintic).
        detector: ``detector(image) -> MarkDetection``; default the sub-pixel detector for the
            scene's mark spec.
        estimator: encoders (4,) [m] → platform pose, the estimate each correction is added
            to; default the least-squares FK of all four encoders. It must be the estimate
            the controller positions by (``forward_3axis`` of U, V, W for a 3-axis joint
            controller), or geometry errors make the corrections drift.
        tolerance: alignment tolerance (default 1 µm, 5 µrad).
        max_cycles: maximum number of moves.
        dt: control period [s].
        settle_timeout: time allowed after a trajectory's end to settle [s] (at least the
            controller's ``settle_budget``, if it has one); the next look is taken then even
            if the controller has not reported the move finished.
        coarse_fraction: a move counts as settled once the controller is at rest within this
            fraction of the move's length (never tighter than the controller's own
            ``settle_tolerance``): a coarse first move need not settle to the final
            tolerance, the next look corrects what is left.
        final_hold: after alignment, hold the pose this long [s] (the same for every
            controller, so internal forces are compared at the same moment); a controller
            with a friction-aware relief (``relief`` attribute) runs it during the hold. The
            hold is not part of the tact time; its traces are in ``AlignmentResult.hold``.
        free_running: cameras run free at the scene's frame rate (a capture waits for the next
            frame start); default triggered cameras (exposure starts on request).
        strict: raise :class:`AlignmentFailed` (with the result) instead of returning a failure.
        keep_images: keep the camera frames in the result.

    Returns:
        The :class:`AlignmentResult`; ``success`` tells whether the tolerance was met.
    """
    tolerance = Tolerance() if tolerance is None else tolerance
    if not isinstance(max_cycles, int | np.integer) or isinstance(max_cycles, bool) \
            or max_cycles < 1:
        raise ParameterError(f"max_cycles must be an integer >= 1, got {max_cycles!r}",
                             name="max_cycles", value=max_cycles)
    settle_timeout = max(positive(settle_timeout, "settle_timeout"),
                         float(getattr(controller, "settle_budget", 0.0)))
    dt = positive(dt, "dt")
    if detector is None:
        from .vision import detect_marks

        spec = scene.spec

        def detector(image: np.ndarray) -> Any:
            return detect_marks(image, spec)

    stage = controller.stage
    estimate = stage.forward if estimator is None else estimator
    fine_tolerance = getattr(controller, "settle_tolerance", None)
    cycles: list[Cycle] = []
    reason, message = "max_cycles", ""
    try:
        clock = 0.0  # tact clock [s]: the frame timing depends on when a capture is asked for
        for index in range(int(max_cycles) + 1):
            if cycles:
                clock += sum(cycles[-1].timing.values())
            state = plant.state
            pose_est = estimate(state.encoders)
            capture = scene.capture(state.pose, t=clock if free_running else None)
            images = tuple(capture.images)
            timing = {"capture": float(capture.t_frame)}
            t0 = time.perf_counter()
            try:
                measured, detections = measure_misalignment(scene, images, detector, pose_est)
            except (MarkNotFound, MisalignmentError) as err:
                timing["vision"] = time.perf_counter() - t0
                cycles.append(Cycle(index, images if keep_images else (), (), None,
                                    scene.true_misalignment(state.pose), pose_est, timing=timing))
                reason, message = "lost_marks", str(err)
                break
            timing["vision"] = time.perf_counter() - t0
            cycle = Cycle(index, images if keep_images else (), detections, measured,
                          scene.true_misalignment(state.pose), pose_est, timing=timing)
            cycles.append(cycle)
            if tolerance.met(measured):
                reason = "aligned"
                break
            if index == max_cycles:
                break
            target = Pose2D(pose_est.x + measured.x, pose_est.y + measured.y,
                            pose_est.phi + measured.phi)
            try:
                cycle.q_target = stage.inverse(target)
            except StrokeError as err:
                reason, message = "stroke", str(err)
                break
            cycle.target = target
            t0 = time.perf_counter()
            try:
                reference = plan(stage, pose_est, target)
            except TrajectoryInfeasible as err:
                reason, message = "plan_infeasible", str(err)
                break
            cycle.timing["planning"] = time.perf_counter() - t0
            cycle.trajectory = reference
            if fine_tolerance is not None:
                controller.settle_tolerance = max(
                    fine_tolerance, coarse_fraction * _move_length(target, pose_est, stage))
            settled, traces, t_motion, t_settle = _track(plant, controller, reference, dt,
                                                         settle_timeout)
            cycle.traces = traces
            cycle.timing["motion"] = t_motion
            cycle.timing["settling"] = t_settle
            cycle.settled = settled  # if not, the next look measures where the stage is anyway
    finally:
        if fine_tolerance is not None:
            controller.settle_tolerance = fine_tolerance
    hold = None
    if reason == "aligned" and final_hold > 0 and cycles[-1].pose_estimate is not None:
        hold = _hold(plant, controller, stage, cycles[-1].pose_estimate, dt, final_hold)
    result = AlignmentResult(reason == "aligned", reason, message, cycles, tolerance,
                             type(controller).__name__, hold)
    if strict and not result.success:
        raise AlignmentFailed(f"alignment failed: {reason}. {message}".strip(), result=result,
                              reason=reason)
    return result


def _track(plant: Any, controller: Any, reference: Any, dt: float, settle_timeout: float, *,
           stop_when_done: bool = True) -> tuple[bool, Traces, float, float]:
    """Run the controller through one move; return (settled, traces, motion [s], settle [s])."""
    state = plant.state
    t_start = state.t
    controller.reset(reference, state.encoders, t=t_start)
    n_max = int(np.ceil((reference.duration + settle_timeout) / dt)) + 1
    rec: dict[str, list] = {k: [] for k in Traces.__dataclass_fields__}
    settled = False
    for _ in range(n_max):
        t = state.t
        if t - t_start >= reference.duration and controller.finished(t):
            settled = True
            if stop_when_done:
                break
        u = controller.step(t, state.encoders)
        state = plant.step(u, dt)
        rec["t"].append(state.t)
        rec["q_ref"].append(reference.sample(state.t - t_start).q)
        rec["pose"].append((state.pose.x, state.pose.y, state.pose.phi))
        rec["encoders"].append(state.encoders)
        rec["u"].append(state.u_applied)
        rec["limb_forces"].append(state.limb_forces)
        rec["internal_force"].append(state.internal_force)
        allocation = getattr(controller, "last_allocation", None)
        rec["qp_time"].append(np.nan if allocation is None else allocation.solve_time)
    traces = Traces(**{k: np.asarray(v, dtype=float) for k, v in rec.items()})
    elapsed = plant.state.t - t_start
    motion = min(reference.duration, elapsed)
    return settled, traces, motion, elapsed - motion


def _move_length(target: Pose2D, start: Pose2D, stage: Stage) -> float:
    """Largest joint stroke of a move [m]."""
    return float(np.max(np.abs(stage.inverse(target, check=False)
                               - stage.inverse(start, check=False))))


def _hold(plant: Any, controller: Any, stage: Stage, pose: Pose2D, dt: float,
          duration: float) -> Traces:
    """Hold ``pose`` for ``duration`` [s], with the controller's relief where it has one."""
    from .control.reference import HoldReference

    allocator = getattr(controller, "allocator", None)
    had_relief = getattr(controller, "relief", None)
    if had_relief is not None:
        controller.relief = not getattr(allocator, "failed", ())
    try:
        reference = HoldReference(stage, pose)
        state = plant.state
        controller.reset(reference, state.encoders, t=state.t)
        _, traces, _, _ = _track(plant, controller, reference, dt, duration,
                                 stop_when_done=False)
    finally:
        if had_relief is not None:
            controller.relief = had_relief
    return traces
