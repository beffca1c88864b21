"""The look-and-move loop: :func:`align`, the simulation loop :func:`track`, and their seams."""

from __future__ import annotations

from .align import (
    FITS,
    Detector,
    PlanFn,
    align,
    default_detectors,
    detect_all,
    fit_misalignment,
    hold_pose,
    measure_misalignment,
    run_from_rest,
    track,
)
from .protocols import CameraRig, Capture, Controller, Plant, PlantState
from .record import FORMAT, VERSION, RecordedLook, RecordedRun, load_run, write_run
from .replay import LookReplay, ReplayReport, replay_run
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

__all__ = ["FITS", "FORMAT", "VERSION", "AlignmentResult", "CameraRig", "Capture", "Controller",
           "Cycle", "Detector", "JointTolerance", "LookReplay", "Plant", "PlantState", "PlanFn",
           "Reason", "RecordedLook", "RecordedRun", "ReplayReport", "RunSummary", "Tolerance",
           "TrackResult", "Traces", "align", "default_detectors", "detect_all",
           "fit_misalignment", "hold_pose", "load_run", "measure_misalignment", "replay_run",
           "run_from_rest", "track", "write_run"]
