"""Commissioning: calibrate the stage size the controllers position by, with a known rotation.

A stage whose true size h differs from its model by Δh/h turns every commanded rotation Δφ
into Δφ·h_model/h_true: a correction of 8 mrad on a stage 0.1 % off leaves 8 µrad, more than
the tolerance, which no servo sees (its encoders agree with the model). The cameras do see it.
:func:`calibrate_stage_size` rotates the platform by ±``rotation`` about its pose, looks at
the marks ``looks`` times at each end, and compares the rotation the cameras measured with
the one the encoders (through the model) report:

    h_true / h_model = (φ̂₊ − φ̂₋) / (φ₊ − φ₋),

φ̂ from the model's forward kinematics of the encoders, φ from the looks (the correction's
rotation falls by exactly the platform's true rotation; the panel does not move). Run once
per machine, on the marks of any panel (or a calibration plate) in view; the stage is left
where it started.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import as_instance, in_range, integer, positive
from ..exceptions import CalibrationError, ParameterError
from ..pose import Pose2D
from ..stage import Stage, paper_stage
from ..stage.kinematics import as_stage
from .align import Detector, PlanFn, _look, default_detectors, per_camera, track
from .protocols import CameraRig, Controller, Plant

#: half the rotation span [rad] and the looks at each end of a calibration by default
ROTATION, LOOKS = 20e-3, 6


@dataclass(frozen=True)
class StageSizeCalibration:
    """What :func:`calibrate_stage_size` measured.

    Attributes:
        h_scale: true stage size over the model's, h_true / h_model.
        rotation_model: rotation between the two ends as the encoders report it [rad].
        rotation_measured: the same rotation as the cameras measured it [rad].
        look_spread: standard deviation of the looks' rotation at one end [rad] (the
            cameras' noise; the ratio's uncertainty is about √2·spread/√looks over the span).
        looks: looks taken at each end.
    """

    h_scale: float
    rotation_model: float
    rotation_measured: float
    look_spread: float
    looks: int

    @property
    def uncertainty(self) -> float:
        """One standard deviation of ``h_scale`` from the cameras' noise (relative)."""
        return math.sqrt(2.0 / self.looks) * self.look_spread / abs(self.rotation_measured)

    def calibrated(self, stage: Stage) -> Stage:
        """``stage`` with its size scaled by ``h_scale`` (:func:`scaled_stage`)."""
        return scaled_stage(stage, self.h_scale)


def scaled_stage(stage: Stage, h_scale: float) -> Stage:
    """``stage`` with its size scaled by ``h_scale`` (the paper's geometry stays closed form)."""
    stage = as_stage(stage)
    h_scale = positive(h_scale, "h_scale")
    if stage.paper_h is not None:
        return paper_stage(h=stage.paper_h * h_scale, stroke=stage.stroke)
    return stage.perturbed(h_scale=h_scale)


def calibrate_stage_size(plant: Plant, rig: CameraRig, controller: Controller, plan: PlanFn, *,
                         rotation: float = ROTATION, looks: int = LOOKS,
                         estimator: Callable[[np.ndarray], Pose2D] | None = None,
                         detector: Detector | Sequence[Detector] | None = None,
                         dt: float | None = None,
                         settle_timeout: float = 0.5) -> StageSizeCalibration:
    """Measure the true stage size relative to the controller's model with a known rotation.

    Args:
        plant: the stage.
        rig: the cameras; the marks must stay in view over ±``rotation``.
        controller: the servo; its ``stage`` is the model being calibrated.
        plan: ``plan(stage, p0, p1) -> Reference`` for the moves.
        rotation: half the rotation span [rad], in (0, 50 mrad].
        looks: looks at each end, 1 .. 100 (the cameras' noise falls as 1/√looks).
        estimator: encoders → pose; default the model's least-squares FK.
        detector: a detector for every camera, or one per camera (default the sub-pixel one
            for each mark spec).
        dt: control period [s]; default the controller's.
        settle_timeout: time allowed after each move to settle [s].

    Returns:
        The :class:`StageSizeCalibration`; ``calibrated(controller.stage)`` is the model to
        build the controllers with.

    Raises:
        ParameterError: an argument out of range.
        CalibrationError: the marks were lost at a look, or a move did not rotate the platform.
    """
    as_instance(plant, Plant, "plant")
    as_instance(rig, CameraRig, "rig")
    as_instance(controller, Controller, "controller")
    for name, fn in (("plan", plan), ("estimator", estimator)):
        if fn is not None and not callable(fn):
            raise ParameterError(f"{name} must be callable, got {fn!r}", name=name)
    rotation = in_range(rotation, "rotation", 0.0, 0.05, lo_open=True)
    looks = integer(looks, "looks", minimum=1, maximum=100)
    if not callable(plan):
        raise ParameterError(f"plan must be callable, got {type(plan).__name__}", name="plan")
    detectors = per_camera(detector, len(rig.cameras)) or default_detectors(rig)
    estimate = controller.stage.forward if estimator is None else estimator
    dt = controller.dt if dt is None else dt
    timeout = max(in_range(settle_timeout, "settle_timeout", 0.0, 60.0, lo_open=True),
                  controller.settle_budget)
    start = estimate(plant.state.encoders)
    ends = []
    for sign in (+1.0, -1.0, 0.0):  # +rotation, −rotation, back where it started
        here = estimate(plant.state.encoders)
        goal = Pose2D(start.x, start.y, start.phi + sign * rotation)
        track(plant, controller, plan(controller.stage, here, goal), dt=dt, timeout=timeout)
        if sign == 0.0:
            break
        measured = []
        for k in range(looks):
            cycle, lost = _look(plant, rig, detectors, estimate, "rigid", k, keep_images=False,
                                t=None)
            if lost is not None or cycle.measured is None:
                raise CalibrationError(f"stage-size calibration: marks lost at "
                                       f"{sign * rotation * 1e3:+.1f} mrad ({lost})")
            measured.append(cycle.measured.phi)
        ends.append((estimate(plant.state.encoders).phi, np.array(measured)))
    (model_plus, phi_plus), (model_minus, phi_minus) = ends
    rotation_model = model_plus - model_minus
    rotation_measured = float(np.mean(phi_minus) - np.mean(phi_plus))
    if abs(rotation_measured) < 0.5 * rotation:
        raise CalibrationError(f"stage-size calibration: the cameras saw "
                               f"{rotation_measured * 1e3:.3f} mrad of a "
                               f"{rotation_model * 1e3:.3f} mrad rotation")
    spread = float(np.sqrt(0.5 * (np.var(phi_plus) + np.var(phi_minus))))
    return StageSizeCalibration(float(rotation_model / rotation_measured), float(rotation_model),
                                rotation_measured, spread, looks)


__all__ = ["LOOKS", "ROTATION", "StageSizeCalibration", "calibrate_stage_size", "scaled_stage"]
