"""The look-and-move loop: :func:`align`, the simulation loop :func:`track`, and their seams."""

from __future__ import annotations

from .align import (
    FITS,
    Detector,
    PlanFn,
    align,
    default_detectors,
    hold_pose,
    measure_misalignment,
    run_from_rest,
    track,
)
from .protocols import CameraRig, Capture, Controller, Plant, PlantState
from .results import (
    AlignmentResult,
    Cycle,
    JointTolerance,
    Reason,
    RunSummary,
    Tolerance,
    Traces,
    TrackResult,
)

__all__ = ["FITS", "AlignmentResult", "CameraRig", "Capture", "Controller", "Cycle", "Detector",
           "JointTolerance", "Plant", "PlantState", "PlanFn", "Reason", "RunSummary",
           "Tolerance", "TrackResult", "Traces", "align", "default_detectors", "hold_pose",
           "measure_misalignment", "run_from_rest", "track"]
