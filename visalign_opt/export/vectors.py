"""Test vectors: what a Python controller did in the closed loop, step by step, as text.

:class:`VectorRecorder` wraps a controller (it implements the same
:class:`~visalign_opt.loop.protocols.Controller` protocol) and records every ``reset`` (time,
encoders, the reference's coefficients, settle tolerance, relief) and every ``step`` (time,
encoders, the returned code and forces). :class:`TestVectors` holds the records and writes the
file the C harness ``va_replay`` reads (its format is documented in ``c/va_replay.c``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import as_instance
from ..control.controllers.relief import Phase
from ..control.reference import HoldReference, Reference
from ..control.trajectory import Trajectory
from ..control.trajectory.laws import JerkLaw, QuinticLaw
from ..exceptions import ParameterError

#: the step's return codes (visalign_step.h): phases
PHASE_CODES = {Phase.IDLE: 0, Phase.MOVE: 1, Phase.SETTLE: 2, Phase.RELIEF: 3, Phase.DONE: 4}
#: the step's fault codes, by the start of the Python controller's fault message
FAULT_CODES = (("non-finite encoder", 16), ("non-finite time", 17), ("encoders ", 18),
               ("encoder readings", 19))
#: codes of a line reference's time law (VA_LAW_*)
LAW_QUINTIC, LAW_JERK = 0, 1


def fault_code(message: str) -> int:
    """The C step's ``VA_FAULT_*`` code for a Python controller's ``fault`` message."""
    for prefix, code in FAULT_CODES:
        if message.startswith(prefix):
            return code
    raise ParameterError(f"no C fault code for the fault {message!r}", name="fault")


def _num(x: float) -> str:
    return repr(float(x))


def _nums(values: Any) -> str:
    return " ".join(_num(v) for v in np.ravel(values))


def reference_record(reference: Reference) -> tuple[str, str]:
    """(kind, coefficients) of a reference: ``"H"`` and the pose, or ``"L"`` and the line.

    Raises:
        ParameterError: a reference the C step cannot sample (only holds and the planner's
            straight-line trajectories with a quintic or piecewise-jerk law).
    """
    if isinstance(reference, HoldReference):
        pose = reference.sample(0.0).pose
        return "H", _nums((pose.x, pose.y, pose.phi))
    if isinstance(reference, Trajectory):
        law = reference.law
        head = [_nums(reference.start.as_array()), _nums(reference.goal.as_array()),
                _nums(reference.q0), _nums(reference.q1)]
        if isinstance(law, QuinticLaw):
            return "L", f"{LAW_QUINTIC} {_num(law.duration)} 0 " + " ".join(head)
        if isinstance(law, JerkLaw):
            n = int(law.jerk.size)
            return "L", (f"{LAW_JERK} {_num(law.duration)} {n} " + " ".join(head) + " "
                         + _nums(law.nodes) + " " + _nums(law.jerk))
    raise ParameterError(f"the C step follows holds and straight-line trajectories, not "
                         f"{type(reference).__name__}", name="reference")


@dataclass
class TestVectors:
    """Recorded resets and steps of a controller, as the harness's text records.

    Attributes:
        lines: one record per line (``H``/``L`` resets, ``S`` steps).
        comments: lines written at the top of the file (what was recorded).
    """

    __test__ = False  # not a pytest class

    lines: list[str] = field(default_factory=list)
    comments: list[str] = field(default_factory=list)

    @property
    def steps(self) -> int:
        """Number of recorded steps."""
        return sum(1 for line in self.lines if line.startswith("S"))

    @property
    def codes(self) -> list[int]:
        """The recorded steps' codes, in order (a phase, or a fault)."""
        return [int(line.split()[6]) for line in self.lines if line.startswith("S")]

    def extend(self, other: TestVectors) -> None:
        """Append the recording of another controller (the harness starts it afresh)."""
        self.lines.append("I")
        self.lines.extend(other.lines)
        self.comments.extend(other.comments)

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write the file ``va_replay`` reads; the path."""
        out = Path(path)
        head = ["# visalign controller test vectors (see va_replay.c for the format)"]
        head += [f"# {c}" for c in self.comments]
        out.write_text("\n".join(head + self.lines) + "\n")
        return out


class VectorRecorder:
    """A controller that records every reset and step of the controller it wraps.

    Args:
        controller: a :class:`~visalign_opt.control.RedundantQPController` (or anything with
            its ``phase`` and ``fault``).
        vectors: where to append (default a new :class:`TestVectors`).

    Everything else (``stage``, ``dt``, ``settle_budget``, ``finished`` …) is the wrapped
    controller's.

    Raises:
        ParameterError: ``controller`` not a controller, ``vectors`` not TestVectors.
    """

    def __init__(self, controller: Any, vectors: TestVectors | None = None) -> None:
        from ..loop.protocols import Controller

        self.controller = as_instance(controller, Controller, "controller")
        self.vectors = as_instance(vectors, TestVectors, "vectors", optional=True) or TestVectors()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.controller, name)

    def reset(self, reference: Reference, encoders: object, t: float = 0.0, *,
              settle_tolerance: float | None = None, relief: bool | None = None) -> None:
        """The wrapped controller's ``reset``, recorded."""
        kind, coefficients = reference_record(reference)
        self.controller.reset(reference, encoders, t, settle_tolerance=settle_tolerance,
                              relief=relief)
        tol = -1.0 if settle_tolerance is None else float(settle_tolerance)
        flag = -1 if relief is None else int(bool(relief))
        self.vectors.lines.append(f"{kind} {_num(t)} {_nums(encoders)} {_num(tol)} {flag} "
                                  f"{coefficients}")

    def step(self, t: float, encoders: object) -> np.ndarray:
        """The wrapped controller's ``step``, recorded with its code."""
        enc = np.array(encoders, dtype=float)
        u = self.controller.step(t, encoders)
        fault = self.controller.fault
        code = fault_code(fault) if fault is not None else PHASE_CODES[self.controller.phase]
        time = float(t) if isinstance(t, int | float) else math.nan
        self.vectors.lines.append(f"S {_num(time)} {_nums(enc)} {code} {_nums(u)}")
        return u

    def finished(self, t: float) -> bool:
        """The wrapped controller's ``finished``."""
        return bool(self.controller.finished(t))


__all__ = ["FAULT_CODES", "LAW_JERK", "LAW_QUINTIC", "PHASE_CODES", "TestVectors",
           "VectorRecorder", "fault_code", "reference_record"]
