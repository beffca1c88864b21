"""What every stage controller shares: the nominal model, encoder checks, move bookkeeping.

Controllers see only what a real controller sees: encoder readings, their own commands, the
nominal stage model and the nominal plant parameters (masses, friction). Each follows the
:class:`~visalign_opt.loop.protocols.Controller` protocol::

    ctrl.reset(reference, encoders, t=0.0)   # start a move from the current readings
    u = ctrl.step(t, encoders)               # motor forces (U, V, W, X) [N], shape (4,)
    ctrl.finished(t)                          # move (and relief) done, at rest by measurement

Their gains come from the discrete-time design of :mod:`visalign_opt.control.servo`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..._validate import as_array, drive_delay, flag, instant, positive, real
from ...exceptions import ControlError, InputError
from ...params import PlantParams, as_plant_params
from ...pose import Pose2D
from ...stage import Stage
from ...stage.kinematics import as_stage
from ..allocation import AllocationResult
from ..reference import Reference, as_reference


class RestDetector:
    """At rest when no encoder moved more than one count over a time window."""

    def __init__(self, resolution: float, window: float) -> None:
        self._tol = 1.5 * max(resolution, 1e-12)
        self.window = window
        self._anchor = np.zeros(4)
        self._since = 0.0

    def reset(self, encoders: np.ndarray, t: float) -> None:
        """Anchor at ``encoders`` [m], shape (4,), at time ``t`` [s]."""
        self._anchor = encoders.copy()
        self._since = t

    def update(self, encoders: np.ndarray, t: float) -> bool:
        """Feed a reading; return True when at rest for the whole window."""
        if np.max(np.abs(encoders - self._anchor)) > self._tol:
            self._anchor = encoders.copy()
            self._since = t
        return t - self._since >= self.window


@njit(cache=True)
def _readings_plausible(enc, mode, limit, closure_limit):  # pragma: no cover - compiled
    """All |encoders| within ``limit`` and |modeᵀ enc| within ``closure_limit`` (False: NaN)."""
    closure = 0.0
    for i in range(enc.shape[0]):
        if not abs(enc[i]) <= limit:
            return False
        closure += mode[i] * enc[i]
    return abs(closure) <= closure_limit


#: closure residual [m] that calibration (base-point, size) errors may add to the readings
GEOMETRY_ALLOWANCE = 250e-6


class ControllerBase:
    """Shared set-up: nominal model, period and reference bookkeeping.

    Subclasses set ``settle_tolerance`` [m] (their own finest settle tolerance) and
    implement ``reset``, ``step``, ``finished`` and ``settle_budget``.

    Fault state: encoder readings that are not finite, or beyond the stroke by more than the
    end stops' compliance (the force limit over the stop stiffness, plus ten counts), or whose
    closure residual ``|nᵀq|`` (U + W − V − X over 2 on the paper stage) is far beyond what the
    limbs' compliance can explain (``closure_limit``: four times the force limit over the limb
    stiffness, plus :data:`GEOMETRY_ALLOWANCE` for calibration errors), or a non-finite time,
    put the controller into a fault. Its documented safe stop is zero force on
    every motor from then on (the stage coasts to rest on its friction; no axis is driven
    further into a stop); ``fault`` names the cause and :func:`~visalign_opt.loop.align`
    reports it. With ``raise_on_fault`` set, ``step`` raises :class:`ControlError` instead.
    ``reset`` clears the fault, and raises :class:`~visalign_opt.exceptions.StrokeError` for a
    reference that ends beyond the controller's :attr:`usable_stroke` (refused before the move).
    """

    settle_tolerance: float
    #: raise :class:`ControlError` on a fault instead of commanding the safe stop
    raise_on_fault: bool = False

    def __init__(self, stage: Stage, params: PlantParams | None, dt: float, *,
                 bandwidth: float, velocity_cutoff: float, settle_max: float) -> None:
        self.stage = as_stage(stage, limbs=4)
        self.params = PlantParams() if params is None else as_plant_params(params)
        self.dt = positive(dt, "dt")
        self.bandwidth = positive(bandwidth, "bandwidth")
        cutoff = positive(velocity_cutoff, "velocity_cutoff")
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff * self.dt)  # low-pass factor
        self.settle_max = positive(settle_max, "settle_max", allow_zero=True)
        self.reference: Reference | None = None
        self.last_allocation: AllocationResult | None = None
        self._t0 = 0.0
        self._at_rest = False
        self._u = np.zeros(4)
        self.fault: str | None = None
        p = self.params
        self._reading_limit = (stage.stroke + p.force_limit / p.hard_stop_stiffness
                               + 10.0 * p.encoder_resolution)  # [m]
        self._closure_mode = np.ascontiguousarray(stage.internal_mode(Pose2D()))
        #: largest closure residual ``|nᵀq|`` the readings may show before a fault [m]
        self.closure_limit = 4.0 * p.force_limit / p.limb_stiffness + GEOMETRY_ALLOWANCE

    @property
    def usable_stroke(self) -> float:
        """The joint stroke this controller can reach, ±[m]: targets beyond it are refused.

        The full stroke here; a controller that brakes before the end stops keeps its margin.
        """
        return self.stage.stroke

    def _begin(self, reference: Reference, encoders: object, t: float) -> np.ndarray:
        as_reference(reference)
        enc = as_array(encoders, "encoders", (4,))
        t = instant(t, "t")
        # a move that ends beyond the usable stroke is refused before it starts (it could only
        # end short, or against the stops)
        end = reference.sample(float(reference.duration))
        self.stage.check_stroke(end.q, limit=self.usable_stroke)
        self.reference = reference
        self._end = end  # where the move ends (the reference's last sample)
        self._t0 = float(t)
        self._duration = float(reference.duration)
        self._at_rest = False
        self._u = np.zeros(4)
        self.fault = None
        return enc

    def _check_encoders(self, encoders: object, t: object = 0.0) -> np.ndarray | None:
        """The readings as a (4,) array, or None in the fault state (after entering it).

        A wrong type is the caller's error and raised even in the fault state: encoders that
        are not a (4,) array of real numbers give :class:`InputError`, a time that is not a
        real number :class:`ParameterError`. A non-finite or out-of-range value is a fault.
        """
        if self.reference is None:
            raise InputError("call reset(reference, encoders) before step()", name="reference")
        if (self.fault is None and isinstance(encoders, np.ndarray) and encoders.shape == (4,)
                and encoders.dtype == np.float64 and isinstance(t, float)
                and math.isfinite(t)):  # an int time takes the checked path below
            if _readings_plausible(encoders, self._closure_mode, self._reading_limit,
                                   self.closure_limit):
                return encoders
        enc = as_array(encoders, "encoders", (4,), finite=False)
        now = real(t, "t")
        if self.fault is not None:
            return None
        if not np.all(np.isfinite(enc)):
            self._enter_fault(f"non-finite encoder readings {enc}")
            return None
        if not math.isfinite(now):
            self._enter_fault(f"non-finite time t = {t}")
            return None
        over = np.flatnonzero(np.abs(enc) > self._reading_limit)
        if over.size:
            names = ", ".join(self.stage.names[i] for i in over)
            self._enter_fault(
                f"encoders {names} read {enc[over] * 1e3} mm, beyond the ±"
                f"{self.stage.stroke * 1e3:g} mm stroke and its end stops")
            return None
        closure = abs(float(self._closure_mode @ enc))
        if closure > self.closure_limit:
            self._enter_fault(
                f"encoder readings {enc} are inconsistent: closure residual {closure * 1e6:.1f}"
                f" µm, far beyond the {self.closure_limit * 1e6:.0f} µm the limbs' compliance "
                "and calibration allow (a slipped or broken encoder?)")
            return None
        return enc

    def _enter_fault(self, why: str) -> None:
        """Safe stop: zero force from now on; raise instead with ``raise_on_fault``."""
        self.fault = why
        self._u = np.zeros(4)
        if self.raise_on_fault:
            raise ControlError(f"controller fault: {why}; the safe stop is zero motor force")

    def _move_tolerance(self, settle_tolerance: float | None) -> float:
        """The settle tolerance of one move [m]: never tighter than the controller's own."""
        if settle_tolerance is None:
            return self.settle_tolerance
        return max(self.settle_tolerance, positive(settle_tolerance, "settle_tolerance",
                                                   allow_zero=True))

    def _move_over(self, t: float) -> bool:
        return instant(t, "t") - self._t0 >= self._duration

    @staticmethod
    def _relief_flag(relief: object) -> bool | None:
        """``reset``'s ``relief``: None (the controller's own choice) or a bool."""
        return None if relief is None else flag(relief, "relief")


__all__ = ["ControllerBase", "RestDetector", "drive_delay"]
