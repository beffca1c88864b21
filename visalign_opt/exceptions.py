"""The library's exception tree.

Every error raised on purpose by visalign_opt derives from :class:`VisalignError`.
Errors that are about a bad argument also derive from :class:`ValueError`, so
``except ValueError`` keeps working for callers who do not know this library.
Foreign failures (OpenCV, OSQP, CasADi, ...) are re-raised as one of these with
``raise ... from err`` and the fix in the message.
"""

from __future__ import annotations

from typing import Any


class VisalignError(Exception):
    """Root of all visalign_opt errors."""


class InputError(VisalignError, ValueError):
    """An argument has the wrong shape, type or a non-finite value.

    Attributes:
        name: the offending parameter's name.
    """

    def __init__(self, message: str, *, name: str | None = None) -> None:
        super().__init__(message)
        self.name = name


class ParameterError(VisalignError, ValueError):
    """A model or configuration parameter is out of its allowed range."""

    def __init__(self, message: str, *, name: str | None = None, value: Any = None) -> None:
        super().__init__(message)
        self.name = name
        self.value = value


class StageGeometryError(VisalignError, ValueError):
    """A stage geometry is invalid (degenerate limb axes, singular Jacobian, ...)."""


class StrokeError(VisalignError, ValueError):
    """A pose needs joint strokes beyond the stage's limits.

    Attributes:
        joints: names of the joints out of stroke, e.g. ``("U", "W")``.
        q: the joint vector that was asked for [m], shape (4,).
        excess: how far each listed joint is beyond its limit [m] (positive).
        limit: the stroke limit [m].
    """

    def __init__(
        self,
        message: str,
        *,
        joints: tuple[str, ...] = (),
        q: Any = None,
        excess: tuple[float, ...] = (),
        limit: float | None = None,
    ) -> None:
        super().__init__(message)
        self.joints = joints
        self.q = q
        self.excess = excess
        self.limit = limit


class KinematicsError(VisalignError):
    """Forward kinematics failed to converge or the readings cannot be explained."""


class MisalignmentError(VisalignError, ValueError):
    """Marks are degenerate (coincident, too few) so no correction can be computed."""


class VisionError(VisalignError):
    """Base of vision-front-end errors."""


class MarkNotFound(VisionError):
    """Marks could not be found reliably in an image.

    Attributes:
        status: the detector's status string (``"no_marks"``, ``"ambiguous"``, ...).
        detection: the partial detection result, when there is one.
    """

    def __init__(self, message: str, *, status: str = "", detection: Any = None) -> None:
        super().__init__(message)
        self.status = status
        self.detection = detection


class CalibrationError(VisionError):
    """Camera calibration could not be computed from the given data."""


class ControlError(VisalignError):
    """Base of control-layer errors."""


class AllocationInfeasible(ControlError):
    """The force-allocation QP has no verified solution (infeasible, bad data, solver failed).

    Attributes:
        problem: the QP data of the step (an ``AllocationProblem``).
        result: what lenient mode would have returned for the same step (an
            ``AllocationResult`` with ``found`` False, its ``status`` naming why, e.g.
            ``"infeasible_rows"``, and ``u`` the safe command named by ``safe_command``), or
            None.
    """

    def __init__(self, message: str, *, problem: Any = None, result: Any = None) -> None:
        super().__init__(message)
        self.problem = problem
        self.result = result


class TrajectoryInfeasible(ControlError):
    """A trajectory could not be planned within the given limits (or the planner's budget).

    Attributes:
        diagnostics: solver statistics and return status; from the planner's solve loop a
            dict with ``reason`` (``"solver_failed"``, ``"iteration_limit"``,
            ``"time_limit"`` or ``"not_converged"``), ``statuses``, ``iterations``, ``elapsed_s``,
            ``time_limit_s`` and ``T_k``.
    """

    def __init__(self, message: str, *, diagnostics: Any = None) -> None:
        super().__init__(message)
        self.diagnostics = diagnostics


class StrokeInfeasible(TrajectoryInfeasible, StrokeError):
    """A move whose end is beyond the (usable) stroke, refused by the planner.

    Both a :class:`TrajectoryInfeasible` (the planner's failure) and a :class:`StrokeError`
    (its cause, with ``joints``, ``q``, ``excess`` and ``limit``), so that a move is refused
    once, by the first of planner, reference and controller to see it, with the error the
    controller's ``reset`` would give.
    """

    def __init__(self, message: str, *, joints: tuple[str, ...] = (), q: Any = None,
                 excess: tuple[float, ...] = (), limit: float | None = None,
                 diagnostics: Any = None) -> None:
        StrokeError.__init__(self, message, joints=joints, q=q, excess=excess, limit=limit)
        self.diagnostics = diagnostics


class SimulationError(VisalignError):
    """The simulator hit a state it cannot integrate (diverged, non-finite input)."""


class AlignmentFailed(VisalignError):
    """A look-and-move alignment did not reach its tolerance (strict mode).

    Attributes:
        result: the :class:`~visalign_opt.loop.AlignmentResult` so far.
        reason: a short machine-readable reason (``"lost_marks"``, ``"stroke"``, ...).
    """

    def __init__(self, message: str, *, result: Any = None, reason: str = "") -> None:
        super().__init__(message)
        self.result = result
        self.reason = reason


class StationError(VisalignError):
    """The operator station cannot do what was asked (:mod:`visalign_opt.station`)."""


class StationBusy(StationError):
    """A run is already in progress: the station runs one alignment at a time.

    Attributes:
        run_id: the id of the run in progress.
    """

    def __init__(self, message: str, *, run_id: str = "") -> None:
        super().__init__(message)
        self.run_id = run_id


class RunNotFound(StationError, LookupError):
    """No run of the operator station has this id."""


class CompilerNotFound(VisalignError):
    """No C compiler to build the exported controller step (set ``CC`` or install ``cc``)."""
