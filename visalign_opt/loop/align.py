"""Look-and-move visual alignment: capture, detect, misalignment, IK, plan, track, settle, repeat.

:func:`align` runs cycles on a :class:`~visalign_opt.loop.protocols.Plant` (the simulator, or a
real stage) and a :class:`~visalign_opt.loop.protocols.CameraRig` (anything that captures one
frame per camera for a platform pose) until the measured misalignment is within tolerance.
:func:`track` is the one simulation loop: it runs a controller through one reference and
records the traces; benchmarks, experiments and tests use it too.

Tact time is simulated stage time plus measured compute time: capture (frame wait and
read-out, from the scene's frame timing), vision compute (wall time of the detector on this
machine), planning (wall time of the planner), motion (the trajectory's duration) and settling
(from the end of the trajectory until the controller reports it is finished).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validate import as_instance, choice, flag, in_range, integer, positive
from ..control.reference import Reference
from ..exceptions import (
    AlignmentFailed,
    InputError,
    MarkNotFound,
    MisalignmentError,
    ParameterError,
    StrokeError,
    TrajectoryInfeasible,
)
from ..pose import Pose2D, as_pose
from ..stage import Stage, misalignment, misalignment_paper
from .protocols import CameraRig, Controller, Plant
from .record import new_run_folder, write_run
from .results import FITS, AlignmentResult, Cycle, Reason, Tolerance
from .track import hold_pose, run_from_rest, track

if TYPE_CHECKING:
    from ..vision.camera import Camera

#: builds the reference for one move: (stage, p0, p1) -> Reference
PlanFn = Callable[[Stage, Pose2D, Pose2D], Reference]
#: a mark detector: image (H, W) -> MarkDetection
Detector = Callable[[np.ndarray], Any]


def default_detectors(rig: CameraRig) -> tuple[Detector, ...]:
    """The sub-pixel detector per camera, each for the mark spec in that camera's pixels."""
    from ..vision import detect_marks

    as_instance(rig, CameraRig, "rig")

    def make(spec: Any) -> Detector:
        return lambda image: detect_marks(image, spec)

    return tuple(make(spec) for spec in rig.specs)


def per_camera(detector: Detector | Sequence[Detector] | None,
               n: int) -> tuple[Detector, ...] | None:
    """``detector`` as one detector per camera (``n``), or None when it is None.

    Raises:
        ParameterError: neither None, a callable, nor ``n`` callables.
    """
    if detector is None:
        return None
    if callable(detector):
        return (detector,) * n
    if isinstance(detector, Sequence) and not isinstance(detector, str | bytes) and len(
            detector) == n and all(callable(d) for d in detector):
        return tuple(detector)
    raise ParameterError(f"detector must be None, a callable or one callable per camera "
                         f"({n}), got {detector!r}", name="detector")


def measure_misalignment(rig: CameraRig, images: Sequence[np.ndarray],
                         detectors: Sequence[Detector], pose_estimate: Pose2D, *,
                         fit: str = "rigid") -> tuple[Pose2D, tuple[Any, ...]]:
    """Detect the marks in each camera's frame and fit the correction.

    Args:
        rig: the cameras (their calibration turns pixels into stage coordinates).
        images: one frame per camera.
        detectors: one detector per camera (:func:`default_detectors`).
        pose_estimate: the platform pose from the encoders when the frames were taken.
        fit: one of :data:`FITS`.

    Returns:
        (correction, detections): see :func:`fit_misalignment`.

    Raises:
        MarkNotFound: a camera's frame does not give both marks.
        MisalignmentError: the marks cannot define a correction.
    """
    detections = detect_all(images, detectors)
    return fit_misalignment(as_instance(rig, CameraRig, "rig").cameras, detections,
                            pose_estimate, fit=fit), detections


def detect_all(images: Sequence[np.ndarray], detectors: Sequence[Detector]) -> tuple[Any, ...]:
    """Each camera's detection: ``detectors[k](images[k])`` (same number of each)."""
    if len(images) != len(detectors):
        raise ParameterError(f"need one detector per frame, got {len(detectors)} for "
                             f"{len(images)} frames", name="detectors")
    return tuple(detector(image) for detector, image in zip(detectors, images, strict=True))


def fit_misalignment(cameras: Sequence[Camera], detections: Sequence[Any],
                     pose_estimate: Pose2D, *, fit: str = "rigid") -> Pose2D:
    """The correction from each camera's detected ring and cross centres.

    Args:
        cameras: the calibrated cameras (a rig's ``cameras``), one per detection.
        detections: one :class:`~visalign_opt.vision.MarkDetection` per camera.
        pose_estimate: the platform pose from the encoders when the frames were taken.
        fit: one of :data:`FITS`.

    Returns:
        With ``fit="rigid"`` the rigid move of the mask marks onto the panel marks about the
        platform's current centre (``pose_estimate``'s translation); with ``"paper"`` the
        paper's midpoint misalignment, which is that move only when the marks' midpoint is
        the rotation centre.

    Raises:
        MarkNotFound: a camera's detection lacks a mark (the first such camera).
        MisalignmentError: the marks cannot define a correction.
    """
    from ..vision import Camera, MarkDetection

    as_pose(pose_estimate, "pose_estimate")
    choice(fit, "fit", FITS)
    cameras = _sequence_of(cameras, Camera, "cameras")
    detections = _sequence_of(detections, MarkDetection, "detections")
    if len(cameras) != len(detections):
        raise InputError(f"one detection per camera: {len(cameras)} cameras, "
                         f"{len(detections)} detections", name="detections")
    mask, panel = [], []
    for camera, det in zip(cameras, detections, strict=True):
        if not det.ok or det.circle is None or det.cross is None:
            raise MarkNotFound(f"camera at {camera.position}: marks not found ({det.status})",
                               status=det.status, detection=det)
        mask.append(camera.to_stage(det.circle))
        panel.append(camera.to_stage(det.cross))
    if fit == "paper":
        return misalignment_paper(np.array(panel), np.array(mask))
    return misalignment(np.array(panel), np.array(mask),
                        center=(pose_estimate.x, pose_estimate.y))


def _sequence_of(items: object, cls: type, name: str) -> tuple[Any, ...]:
    """``items`` as a tuple of ``cls`` instances (a list or tuple of them), else raise."""
    if not isinstance(items, list | tuple):
        raise InputError(f"{name} must be a list or tuple of {cls.__name__}, got "
                         f"{type(items).__name__}", name=name)
    for item in items:
        as_instance(item, cls, name)
    return tuple(items)


def align(
    plant: Plant,
    scene: CameraRig,
    controller: Controller,
    plan: PlanFn,
    *,
    detector: Detector | Sequence[Detector] | None = None,
    estimator: Callable[[np.ndarray], Pose2D] | None = None,
    fit: str = "rigid",
    tolerance: Tolerance | None = None,
    max_cycles: int = 4,
    dt: float | None = None,
    settle_timeout: float = 0.5,
    coarse_fraction: float = 0.01,
    final_hold: float = 0.0,
    free_running: bool = False,
    strict: bool = False,
    keep_images: bool = True,
    record: str | os.PathLike[str] | None = None,
    on_look: Callable[[Cycle], None] | None = None,
) -> AlignmentResult:
    """Align the mask to the panel by look-and-move cycles.

    Args:
        plant: the stage (:class:`~visalign_opt.loop.protocols.Plant`).
        scene: the cameras (:class:`~visalign_opt.loop.protocols.CameraRig`).
        controller: the servo (:class:`~visalign_opt.loop.protocols.Controller`).
        plan: ``plan(stage, p0, p1) -> Reference`` for each move (the planner or a quintic).
        detector: ``detector(image) -> MarkDetection`` for every camera, or one per camera;
            default the sub-pixel detector for each camera's mark spec (``scene.specs``).
        estimator: encoders (4,) [m] → platform pose, the estimate each correction is added
            to; default the least-squares FK of all four encoders. It must be the estimate
            the controller positions by (``forward_3axis`` of U, V, W for a 3-axis joint
            controller), or geometry errors make the corrections drift.
        fit: how mark centres become a correction, one of :data:`FITS` (default the exact
            rigid fit about the platform's rotation centre; ``"paper"`` for eqs. 1-5).
        tolerance: alignment tolerance (default 1 µm, 5 µrad).
        max_cycles: maximum number of moves, 1 .. 1000.
        dt: control period [s]; default the controller's ``dt``.
        settle_timeout: time allowed after a trajectory's end to settle [s] (at least the
            controller's ``settle_budget``); the next look is taken then even if the
            controller has not reported the move finished; at most 60 s.
        coarse_fraction: a move counts as settled once the controller is at rest within this
            fraction of the move's length (never tighter than the controller's own settle
            tolerance): a coarse first move need not settle to the final tolerance, the next
            look corrects what is left; in (0, 1].
        final_hold: after alignment, hold the pose this long [s] (the same for every
            controller, so internal forces are compared at the same moment); the controller
            runs its internal-force relief then, if it has one. The hold is not part of the
            tact time; its traces are in ``AlignmentResult.hold``. In [0, 60] s.
        free_running: cameras run free at the scene's frame rate (a capture waits for the next
            frame start); default triggered cameras (exposure starts on request).
        strict: raise :class:`AlignmentFailed` (with the result) instead of returning a failure.
        keep_images: keep the camera frames in the result.
        record: a new (or empty) folder to write the run to — every frame, detection,
            command and encoder trace (:mod:`visalign_opt.loop.record`; replay it with
            :func:`~visalign_opt.loop.replay.replay_run` or ``visalign replay``); needs
            ``keep_images``. Written before a strict failure is raised.
        on_look: called with each :class:`Cycle` right after its look (frames, detections,
            measured and true misalignment, capture and vision times), the look after the
            hold included; the loop fills in the rest of the same object (target, traces,
            planning, motion and settling times) as the cycle goes on. For live displays.

    Returns:
        The :class:`AlignmentResult`; ``success`` tells whether the tolerance was met.

    Raises:
        ParameterError: an argument of the wrong type or out of its range (checked before
            the first capture).
        AlignmentFailed: ``strict`` and the tolerance was not met.
        InputError: ``record`` is not an empty folder or cannot be written.
    """
    # -- arguments (all checked before the first capture) --------------------------------
    for name, obj, kind in (("plant", plant, Plant), ("scene", scene, CameraRig),
                            ("controller", controller, Controller)):
        if not isinstance(obj, kind):
            raise ParameterError(f"{name} must implement the {kind.__name__} protocol, got "
                                 f"{type(obj).__name__}", name=name)
    if not callable(plan):
        raise ParameterError(f"plan must be callable, got {type(plan).__name__}", name="plan")
    if on_look is not None and not callable(on_look):
        raise ParameterError(f"on_look must be callable or None, got "
                             f"{type(on_look).__name__}", name="on_look")
    if estimator is not None and not callable(estimator):
        raise ParameterError(f"estimator must be callable or None, got "
                             f"{type(estimator).__name__}", name="estimator")
    if not isinstance(fit, str) or fit not in FITS:
        raise ParameterError(f"fit must be one of {list(FITS)}, got {fit!r}", name="fit")
    if fit == "paper" and len(scene.cameras) != 2:
        raise ParameterError(f"fit 'paper' needs exactly 2 cameras, got {len(scene.cameras)}",
                             name="fit")
    tolerance = Tolerance() if tolerance is None else tolerance
    if not isinstance(tolerance, Tolerance):
        raise ParameterError(f"tolerance must be a Tolerance, got {type(tolerance).__name__}",
                             name="tolerance")
    max_cycles = integer(max_cycles, "max_cycles", minimum=1, maximum=1000)
    # waits are simulated stage time: 60 s is far beyond any settle or hold, yet bounded
    settle_timeout = max(in_range(settle_timeout, "settle_timeout", 0.0, 60.0, lo_open=True),
                         float(controller.settle_budget))
    dt = positive(controller.dt if dt is None else dt, "dt")
    coarse_fraction = in_range(coarse_fraction, "coarse_fraction", 0.0, 1.0, lo_open=True)
    final_hold = in_range(final_hold, "final_hold", 0.0, 60.0)
    free_running = flag(free_running, "free_running")
    strict = flag(strict, "strict")
    keep_images = flag(keep_images, "keep_images")
    if record is not None:
        if not keep_images:
            raise ParameterError("record needs keep_images=True (a recorded run keeps its "
                                 "frames)", name="record")
        new_run_folder(record)  # refused before the first capture, not after the run
    detectors = per_camera(detector, len(scene.cameras)) or default_detectors(scene)
    stage = controller.stage
    estimate = stage.forward if estimator is None else estimator
    cycles: list[Cycle] = []
    reason, message = Reason.MAX_CYCLES, ""
    clock = 0.0  # tact clock [s]: the frame timing depends on when a capture is asked for
    for index in range(int(max_cycles) + 1):
        if cycles:
            clock += sum(cycles[-1].timing.values())
        cycle, lost = _look(plant, scene, detectors, estimate, fit, index,
                            keep_images=keep_images, t=clock if free_running else None)
        cycles.append(cycle)
        if on_look is not None:
            on_look(cycle)
        measured, pose_est = cycle.measured, cycle.pose_estimate
        if lost is not None or measured is None:
            reason, message = Reason.LOST_MARKS, lost or ""
            break
        if tolerance.met(measured):
            reason = Reason.ALIGNED
            break
        if index == max_cycles:
            break
        target = Pose2D(pose_est.x + measured.x, pose_est.y + measured.y,
                        pose_est.phi + measured.phi)
        try:  # refused before the move: a target the controller cannot reach
            cycle.q_target = stage.inverse(target)
            stage.check_stroke(cycle.q_target, limit=controller.usable_stroke)
        except StrokeError as err:
            reason, message = Reason.STROKE, str(err)
            break
        cycle.target = target
        t0 = time.perf_counter()
        try:
            reference = plan(stage, pose_est, target)
        except StrokeError as err:  # a planner given the usable stroke refused the goal
            reason, message = Reason.STROKE, str(err)
            break
        except TrajectoryInfeasible as err:
            reason, message = Reason.PLAN_INFEASIBLE, str(err)
            break
        cycle.timing["planning"] = time.perf_counter() - t0
        cycle.trajectory = reference
        q_start = stage.inverse(pose_est, check=False)
        move_length = float(np.max(np.abs(cycle.q_target - q_start)))  # largest stroke [m]
        try:  # the controller refuses a plan that ends beyond its usable stroke
            run = track(plant, controller, reference, dt=dt, timeout=settle_timeout,
                        settle_tolerance=coarse_fraction * move_length)
        except StrokeError as err:
            reason, message = Reason.STROKE, str(err)
            break
        cycle.traces = run.traces
        cycle.timing["motion"] = run.motion
        cycle.timing["settling"] = run.settling
        cycle.settled = run.settled  # if not, the next look measures where the stage is anyway
        if controller.fault is not None:
            reason, message = Reason.FAULT, f"controller fault: {controller.fault}"
            break
    hold, final_look = None, None
    if reason == Reason.ALIGNED and final_hold > 0 and cycles[-1].pose_estimate is not None:
        hold = hold_pose(plant, controller, cycles[-1].pose_estimate, dt=dt,
                         duration=final_hold)
        final_look, _ = _look(plant, scene, detectors, estimate, fit, len(cycles),
                              keep_images=keep_images, t=None)
        if on_look is not None:
            on_look(final_look)
    result = AlignmentResult(reason == Reason.ALIGNED, reason, message, cycles, tolerance,
                             type(controller).__name__, hold, final_look)
    if record is not None:
        write_run(result, record, scene, fit=fit, custom_detector=detector is not None)
    if strict and not result.success:
        raise AlignmentFailed(f"alignment failed: {reason}. {message}".strip(), result=result,
                              reason=str(reason))
    return result


def _look(plant: Plant, scene: CameraRig, detectors: Sequence[Detector],
          estimate: Callable[[np.ndarray], Pose2D], fit: str, index: int, *,
          keep_images: bool, t: float | None) -> tuple[Cycle, str | None]:
    """Capture, detect and measure once; the cycle, and why the marks were lost (or None).

    ``t`` is the tact time of the capture request (free-running cameras), or None.
    """
    state = plant.state
    pose_est = estimate(state.encoders)
    capture = scene.capture(state.pose, t=t)
    images = tuple(capture.images)
    timing = {"capture": float(capture.t_frame)}
    t0 = time.perf_counter()
    detections = detect_all(images, detectors)  # every camera's, kept when marks are lost
    measured: Pose2D | None
    try:
        measured, lost = fit_misalignment(scene.cameras, detections, pose_est, fit=fit), None
    except (MarkNotFound, MisalignmentError) as err:
        measured, lost = None, str(err)
    timing["vision"] = time.perf_counter() - t0
    return Cycle(index, images if keep_images else (), detections, measured,
                 scene.true_misalignment(state.pose), pose_est, timing=timing), lost


__all__ = ["FITS", "Detector", "PlanFn", "align", "default_detectors", "detect_all",
           "fit_misalignment", "hold_pose", "measure_misalignment", "per_camera",
           "run_from_rest", "track"]
