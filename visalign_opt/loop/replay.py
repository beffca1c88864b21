"""Replay a recorded run's vision: detect again on its frames, measure again, compare.

:func:`replay_run` re-runs the detector on every recorded frame and the misalignment fit on
the recorded pose estimates, with the recorded cameras and mark specs, and reports every
difference from what the machine computed: the way a field engineer checks, at home, what a
machine saw (or what a changed detector would have seen).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import MarkNotFound, MisalignmentError, ParameterError
from ..pose import Pose2D
from .align import Detector, detect_all, fit_misalignment, per_camera
from .record import RecordedRun, load_run

#: the detection fields compared exactly
COMPARED = ("status", "circle", "cross", "cross_angle", "circle_radii")


@dataclass(frozen=True)
class LookReplay:
    """One look, recorded against replayed.

    Attributes:
        index: the look's number.
        after_hold: the look after the hold.
        statuses: the replayed detection status per camera.
        detections_equal: per camera, every field of :data:`COMPARED` identical.
        centre_diff_px: largest difference of a ring or cross centre over the cameras [px]
            (0.0 when identical; inf when one of the two found no mark).
        recorded: the misalignment the machine measured, or None.
        replayed: the misalignment measured again, or None.
        misalignment_diff: largest of ``|Δx|``, ``|Δy|`` [m] and ``|Δφ|`` [rad] between the
            two (0.0 when both are None; inf when only one is).
    """

    index: int
    after_hold: bool
    statuses: tuple[str, ...]
    detections_equal: tuple[bool, ...]
    centre_diff_px: float
    recorded: Pose2D | None
    replayed: Pose2D | None
    misalignment_diff: float


@dataclass(frozen=True)
class ReplayReport:
    """What :func:`replay_run` found.

    Attributes:
        path: the recorded run's folder.
        looks: one :class:`LookReplay` per recorded look.
        tolerance: largest misalignment difference still counted as reproduced [m or rad].
    """

    path: str
    looks: tuple[LookReplay, ...]
    tolerance: float

    @property
    def detections_reproduced(self) -> bool:
        """Every replayed detection equals the recorded one exactly."""
        return all(all(look.detections_equal) for look in self.looks)

    @property
    def max_misalignment_diff(self) -> float:
        """Largest misalignment difference over the looks [m or rad]."""
        return max((look.misalignment_diff for look in self.looks), default=0.0)

    @property
    def reproduced(self) -> bool:
        """Detections identical and every misalignment within ``tolerance``."""
        return self.detections_reproduced and self.max_misalignment_diff <= self.tolerance

    def report(self) -> str:
        """A table per look (px, µm, µrad) and a verdict line."""
        lines = [f"{'look':>5} {'status':<24} {'same':>5} {'Δ centre':>10} "
                 f"{'dx':>9} {'dy':>9} {'dφ':>9} {'Δ misalign':>11}",
                 f"{'':>5} {'':<24} {'':>5} {'[px]':>10} {'[µm]':>9} {'[µm]':>9} "
                 f"{'[µrad]':>9} {'[m|rad]':>11}"]
        for look in self.looks:
            label = "hold" if look.after_hold else str(look.index)
            m = look.replayed
            meas = (f"{m.x * 1e6:9.3f} {m.y * 1e6:9.3f} {m.phi * 1e6:9.2f}" if m is not None
                    else f"{'—':>9} {'—':>9} {'—':>9}")
            same = "yes" if all(look.detections_equal) else "NO"
            lines.append(f"{label:>5} {'/'.join(look.statuses):<24} {same:>5} "
                         f"{look.centre_diff_px:10.2e} {meas} {look.misalignment_diff:11.2e}")
        verdict = ("reproduced" if self.reproduced else "DIFFERS")
        lines.append(f"{verdict}: {len(self.looks)} look(s); detections "
                     f"{'identical' if self.detections_reproduced else 'differ'}; largest "
                     f"misalignment difference {self.max_misalignment_diff:.2e} (allowed "
                     f"{self.tolerance:.0e})")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (SI units; inf written as None)."""
        def num(v: float) -> float | None:
            return v if math.isfinite(v) else None

        def pose(p: Pose2D | None) -> list[float] | None:
            return None if p is None else [p.x, p.y, p.phi]

        return {"path": self.path, "reproduced": self.reproduced,
                "detections_reproduced": self.detections_reproduced,
                "max_misalignment_diff": num(self.max_misalignment_diff),
                "tolerance": self.tolerance,
                "looks": [{"index": look.index, "after_hold": look.after_hold,
                           "statuses": list(look.statuses),
                           "detections_equal": list(look.detections_equal),
                           "centre_diff_px": num(look.centre_diff_px),
                           "recorded": pose(look.recorded), "replayed": pose(look.replayed),
                           "misalignment_diff": num(look.misalignment_diff)}
                          for look in self.looks]}


def replay_run(run: str | os.PathLike[str] | RecordedRun, *,
               detector: Detector | Sequence[Detector] | None = None,
               tolerance: float = 1e-12) -> ReplayReport:
    """Detect and measure again on a recorded run's frames; compare with the recording.

    Args:
        run: the recorded run's folder (or a :class:`RecordedRun` from :func:`load_run`).
        detector: ``detector(image) -> MarkDetection`` for every camera, or one per camera;
            default the method each recorded detection names, with the recorded mark spec
            (a run recorded with a caller's detector needs it given again).
        tolerance: largest misalignment difference counted as reproduced [m or rad].

    Returns:
        The :class:`ReplayReport`.

    Raises:
        InputError: not a recorded run, or a frame missing or unreadable.
        ParameterError: a run recorded with a custom detector and no ``detector`` given, or
            a bad ``detector`` or ``tolerance``.
    """
    from .._validate import positive

    recorded = run if isinstance(run, RecordedRun) else load_run(run)
    tolerance = positive(tolerance, "tolerance", allow_zero=True)
    detectors = per_camera(detector, len(recorded.cameras))
    if detectors is None and recorded.detector == "custom":
        raise ParameterError("this run was recorded with a custom detector: pass it as "
                             "detector=", name="detector")
    looks = tuple(_replay_look(recorded, look, detectors) for look in recorded.looks)
    return ReplayReport(str(recorded.path), looks, tolerance)


def _replay_look(run: RecordedRun, look: Any,
                 detectors: tuple[Detector, ...] | None) -> LookReplay:
    images = [run.image(look, k) for k in range(len(run.cameras))]
    if detectors is None:  # each camera's recorded method, with its recorded spec
        detectors = tuple(_recorded_detector(d.get("method", "subpixel"), spec)
                          for d, spec in zip(look.detections, run.specs, strict=True))
    found = detect_all(images, detectors)
    detections = [d.to_dict() for d in found]
    replayed: Pose2D | None
    try:
        replayed = fit_misalignment(run.cameras, found, look.pose_estimate, fit=run.fit)
    except (MarkNotFound, MisalignmentError):
        replayed = None
    equal = tuple(_same(a, b) for a, b in zip(look.detections, detections, strict=True))
    return LookReplay(look.index, look.after_hold, tuple(str(d["status"]) for d in detections),
                      equal, _centre_diff(look.detections, detections), look.measured,
                      replayed, _pose_diff(look.measured, replayed))


def _recorded_detector(method: str, spec: Any) -> Detector:
    from ..vision import detect_marks

    return lambda image: detect_marks(image, spec, method=method)


def _same(recorded: dict[str, Any], replayed: dict[str, Any]) -> bool:
    """Every compared field equal (JSON lists against tuples compared as lists)."""
    def norm(v: Any) -> Any:
        return list(v) if isinstance(v, tuple | list) else v

    return all(norm(recorded.get(k)) == norm(replayed.get(k)) for k in COMPARED)


def _centre_diff(recorded: Sequence[dict[str, Any]],
                 replayed: Sequence[dict[str, Any]]) -> float:
    """Largest ring/cross centre difference [px] over the cameras (inf: found in one only)."""
    worst = 0.0
    for a, b in zip(recorded, replayed, strict=False):
        for key in ("circle", "cross"):
            if (a.get(key) is None) != (b.get(key) is None):
                return math.inf
            if a.get(key) is not None:
                worst = max(worst, float(np.max(np.abs(np.subtract(a[key], b[key])))))
    return worst


def _pose_diff(a: Pose2D | None, b: Pose2D | None) -> float:
    if a is None or b is None:
        return 0.0 if a is b else math.inf
    return max(abs(a.x - b.x), abs(a.y - b.y), abs(a.phi - b.phi))


__all__ = ["COMPARED", "LookReplay", "ReplayReport", "replay_run"]
