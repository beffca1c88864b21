"""What a detection hands back: the statuses, the raw marks of a method, the result object.

This module imports nothing else from :mod:`visalign_opt.vision` (nor OpenCV), so every
other vision module can depend on it without an import cycle, and
``from visalign_opt.vision import MarkDetection`` stays light.
"""

from __future__ import annotations

import numbers
import time
from dataclasses import dataclass, field, fields
from enum import Enum
from typing import Any, NamedTuple

import numpy as np

from .._validate import finite
from ..exceptions import ParameterError

#: the detection methods, in the order the documentation and the CLI list them
METHODS = ("subpixel", "paper", "ncc", "ncc_rot", "pc", "hough")


class Status(str, Enum):
    """Outcome of one detection; the members are strings (``Status.OK == "ok"``).

    ======================  ==========================================================
    value                   meaning
    ======================  ==========================================================
    ``ok``                  both marks found (the ring only for ``hough``)
    ``no_marks``            nothing mark-like (blank, constant or noise-only frame)
    ``circle_missing``      only the cross was found (``cross`` is set)
    ``cross_missing``       only the ring was found (``circle`` is set)
    ``out_of_fov``          a mark (or a mark-sized blob) is cut by the image border
    ``ambiguous``           labels that are not one ring and one cross, or a fit that
                            does not match the mark geometry
    ``one_label_split``     one label that could not be split into ring and cross
    ======================  ==========================================================
    """

    OK = "ok"
    NO_MARKS = "no_marks"
    CIRCLE_MISSING = "circle_missing"
    CROSS_MISSING = "cross_missing"
    OUT_OF_FOV = "out_of_fov"
    AMBIGUOUS = "ambiguous"
    ONE_LABEL_SPLIT = "one_label_split"

    # str() and f-strings give the bare value ("ok"), as the plain strings did
    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)


#: the status values as plain strings, in :class:`Status` order
STATUSES = tuple(s.value for s in Status)


class RawMarks(NamedTuple):
    """What a detection method found, before the status is decided.

    Attributes:
        circle: ring centre (x, y) [px], or None.
        cross: cross centre (x, y) [px], or None.
        angle: cross angle [rad] in [0, π/2), or None.
        radii: fitted (outer, inner) ring radii [px], or None when not fitted.
    """

    circle: tuple[float, float] | None
    cross: tuple[float, float] | None
    angle: float | None
    radii: tuple[float, float] | None = None


@dataclass(frozen=True)
class MarkDetection:
    """Result of :func:`~visalign_opt.vision.detect.detect_marks`.

    Attributes:
        circle: ring (mask mark) centre (x, y) [px], or None.
        cross: cross (panel mark) centre (x, y) [px], or None.
        cross_angle: cross angle [rad] in [0, π/2), or None.
        status: a :class:`Status` (a plain status string given here is converted).
        method: the method used, one of :data:`METHODS`.
        branch: the steps of the Fig. 10 flow taken, e.g. ``("labels=3", "drop_small",
            "two_labels")``; empty for the correlation baselines.
        timings: per-stage wall times [ms], with ``"total"``.
        circle_radii: fitted (outer, inner) ring radii [px] (``subpixel`` only), or None.
        message: a human-readable reason when the status is not ``ok``.
    """

    circle: tuple[float, float] | None
    cross: tuple[float, float] | None
    cross_angle: float | None
    status: Status
    method: str
    branch: tuple[str, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)
    circle_radii: tuple[float, float] | None = None
    message: str = ""

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "status", Status(self.status))
        except ValueError:
            raise ParameterError(f"status must be one of {STATUSES}, got {self.status!r}",
                                 name="status") from None
        for name in ("circle", "cross"):
            point = getattr(self, name)
            if point is None:
                continue
            if (not isinstance(point, tuple | list | np.ndarray) or len(point) != 2
                    or not all(_is_finite_real(v) for v in point)):
                raise ParameterError(f"{name} must be None or two finite numbers (x, y) [px], "
                                     f"got {point!r}", name=name)
            object.__setattr__(self, name, (float(point[0]), float(point[1])))
        if self.cross_angle is not None and not _is_finite_real(self.cross_angle):
            raise ParameterError(f"cross_angle must be None or a finite number, got "
                                 f"{self.cross_angle!r}", name="cross_angle")

    @property
    def ok(self) -> bool:
        """True when the status is ``ok``."""
        return self.status is Status.OK

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (the status as its plain string).

        The fields are immutable (tuples, numbers, strings) but for ``timings``, which is
        copied: one level, where ``dataclasses.asdict`` would copy deeply at 5x the cost (a
        line per frame of a video is written from this).
        """
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["status"] = self.status.value
        d["branch"] = list(self.branch)
        d["timings"] = dict(self.timings)
        return d


def _is_finite_real(value: Any) -> bool:
    """A real scalar (no array, no bool) that the shared validator finds finite."""
    if not isinstance(value, numbers.Real):
        return False
    try:
        finite(value, "value")
    except ParameterError:  # not a real number, beyond the float range, NaN or inf
        return False
    return True


class Timer:
    """Per-stage wall-clock laps of one detection [ms]."""

    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.laps: dict[str, float] = {}

    def lap(self, name: str) -> None:
        """Add the time since the previous lap to stage ``name``."""
        now = time.perf_counter()
        self.laps[name] = self.laps.get(name, 0.0) + (now - self.last) * 1e3
        self.last = now

    def done(self) -> dict[str, float]:
        """The laps with ``"total"``, the time since the timer was made."""
        self.laps["total"] = (time.perf_counter() - self.t0) * 1e3
        return self.laps


class DetectionStop(Exception):
    """Raised inside a method to end the flow with a status other than ``ok``.

    :class:`~visalign_opt.vision.detect.MarkDetector` turns it into a
    :class:`MarkDetection` with no centres; it never reaches the caller.

    Args:
        status: why the flow stopped.
        message: the human-readable reason.
    """

    def __init__(self, status: Status, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
