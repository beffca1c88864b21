"""The allocator's path without a verified solution: why, in words, and the safe command.

A step whose data failed its check (:meth:`_Recovery._rejected`) or whose solver answer was
not verified (:meth:`_Recovery._violation`) ends in :meth:`_Recovery._recover`: the safe
command of :func:`~._safe_kernel.safe_kernel` with ``found=False``, a status and a one-line
detail, or in strict mode :class:`~visalign_opt.exceptions.AllocationInfeasible`.
:class:`~.allocator.RedundantAllocator` inherits these methods.
"""

from __future__ import annotations

import time

import numpy as np

from ...exceptions import AllocationInfeasible
from ...stage import Stage
from ._kernels import (
    ABSENT,
    REJECT_CONTRADICTORY,
    REJECT_NONFINITE,
    VIOLATION_NONFINITE,
    VIOLATION_SHAPE,
    post_kernel,
)
from ._qpdata import _QPData
from ._safe_kernel import (
    SAFE_PROVEN_FEASIBLE,
    SAFE_PROVEN_INFEASIBLE,
    SAFE_STAGE_BRAKING,
    SAFE_STAGE_EXACT,
    SAFE_STAGE_MASK,
    SAFE_STAGE_ZERO,
    safe_kernel,
)
from .backends import QPBackend
from .problem import (
    CHANGED_ALL,
    SAFE_BRAKING,
    SAFE_EXACT,
    SAFE_ZERO,
    STATUS_CONTRADICTORY,
    STATUS_INFEASIBLE,
    STATUS_NONFINITE,
    STATUS_SOLVER_FAILED,
    AllocationProblem,
    AllocationResult,
    failure_numbers,
)

_clock = time.perf_counter
_SAFE_NAMES = {SAFE_STAGE_EXACT: SAFE_EXACT, SAFE_STAGE_BRAKING: SAFE_BRAKING,
               SAFE_STAGE_ZERO: SAFE_ZERO}


class _Recovery:
    """The failure path of :class:`~.allocator.RedundantAllocator` (a base class of it).

    Attributes (set by the allocator):
        stage: the nominal stage (constraint names).
        strict: raise instead of applying the safe command.
        backend_name: the backend's name, for messages.
        u_prev: the smoothness anchor [N], shape (4,).
    """

    stage: Stage
    strict: bool
    backend_name: str
    u_prev: np.ndarray
    _backend: QPBackend
    _changed: int
    _safe_lo: np.ndarray
    _safe_hi: np.ndarray

    def _rejected(self, d: _QPData, code: int, anchor: bool,
                  problem: AllocationProblem | None) -> AllocationResult:
        """A step whose data failed its check (the solver was not called)."""
        t0 = _clock()
        if code & REJECT_NONFINITE:
            parts = [f"{name} {_fmt(value)}" for name, value in (
                ("wrench", d.wrench), ("internal target", d.target),
                ("Jacobian (pose)", d.jac), ("linear term", d.c), ("Hessian", d.H),
                ("rows (q, qd)", d.G), ("lower bounds", d.bl), ("upper bounds", d.bu))
                if not np.all(np.isfinite(value))]
            return self._recover(d, t0, anchor, problem, STATUS_NONFINITE,
                                 "not finite: " + ("; ".join(parts) or "the request"),
                                 called=False)
        if code & REJECT_CONTRADICTORY:
            k = int(np.argmax(d.bl - d.bu))
            return self._recover(d, t0, anchor, problem, STATUS_CONTRADICTORY,
                                 f"{_constraint_name(self.stage, k)}: lower bound "
                                 f"{d.bl[k]:.6g} N above upper bound {d.bu[k]:.6g} N (joint "
                                 "beyond its stroke?)", called=False)
        lo_gap, hi_gap = _reach_gaps(d)
        k = int(np.argmax(np.maximum(lo_gap, hi_gap)))
        return self._recover(d, t0, anchor, problem, STATUS_INFEASIBLE,
                             f"{_constraint_name(self.stage, 4 + k)} beyond what the force "
                             f"bounds can reach by {max(lo_gap[k], hi_gap[k]):.6g} N (stage "
                             "too fast near a stop?)", called=False)

    def _violation(self, d: _QPData, u: object, violated: int) -> str:
        """What the backend's rejected answer violated, in words."""
        head = f"backend {self.backend_name!r} reported a solution that "
        if violated == VIOLATION_SHAPE or violated == VIOLATION_NONFINITE:
            return head + f"is not a finite float vector of shape (4,): {u!r}"
        x = np.asarray(u, dtype=float)
        value = x[violated] if violated < 4 else float(d.G[violated - 4] @ x)
        lo, hi = d.bl[violated], d.bu[violated]
        excess = max(lo - value if lo > -ABSENT else 0.0, value - hi if hi < ABSENT else 0.0)
        return head + (f"violates {_constraint_name(self.stage, violated)} by {excess:.6g} N "
                       f"({value:.6g} N, bounds {lo:.6g} .. {hi:.6g} N)")

    def _recover(self, d: _QPData, t0: float, anchor: bool, problem: AllocationProblem | None,
                 status: str, detail: str, error: Exception | None = None, *,
                 called: bool = True) -> AllocationResult:
        """No verified solution: the safe command, or (strict) AllocationInfeasible.

        Args:
            d: the QP data.
            t0: when the step's solve started [s, perf_counter].
            anchor: make the safe command the next smoothness anchor (lenient mode).
            problem: the problem to attach to an error (default: a copy of ``d``).
            status: the result status (why there is no solution).
            detail: one line explaining it.
            error: the backend's exception, if it raised.
            called: the backend was called (its workspace is then suspect).
        """
        if called:
            self._changed = CHANGED_ALL  # resend everything at the next call
            reset = getattr(self._backend, "reset", None)
            if reset is not None:
                reset()
        u = np.zeros(4)
        if status == STATUS_NONFINITE:
            first = SAFE_STAGE_ZERO
        elif called:  # the data passed its check: the exact solver may still solve it
            first = SAFE_STAGE_EXACT
        else:  # known infeasible
            first = SAFE_STAGE_BRAKING
        stage = safe_kernel(d.H, d.c, d.G, d.bl, d.bu, first, u, self._safe_lo, self._safe_hi)
        # the status names the problem, whatever the backend said about it
        if stage & SAFE_PROVEN_INFEASIBLE:
            status = STATUS_INFEASIBLE
            detail += "; the rows admit no u within the force bounds (active-set check)"
        elif stage & SAFE_PROVEN_FEASIBLE and status == STATUS_INFEASIBLE:
            status = STATUS_SOLVER_FAILED
            detail += ", but the rows do admit a u within the force bounds (active-set check)"
        residual = np.empty(3)
        active = np.zeros(8, dtype=np.bool_)
        _, limited, _ = post_kernel(u, d.jac, d.n, d.wrench, d.G, d.bl, d.bu, residual, active)
        result = AllocationResult(False, u, *failure_numbers(d.jac, d.n, d.wrench, u), active,
                                  _clock() - t0, status, limited,
                                  _SAFE_NAMES[stage & SAFE_STAGE_MASK], detail)
        if self.strict:
            raise AllocationInfeasible(
                f"allocation not found ({status}): {detail}; use strict=False to apply the safe "
                f"command ({result.safe_command}, attached here as .result)",
                problem=d.problem() if problem is None else problem, result=result) from error
        if anchor:
            self.u_prev = u
        return result



def _fmt(values: object) -> str:
    """A one-line text of an array for a message."""
    return np.array2string(np.asarray(values), precision=4, separator=", ",
                           max_line_width=10**6).replace("\n", "")


def _constraint_name(stage: Stage, k: int) -> str:
    """The name of constraint k: 0..3 the force bound of a joint, 4..7 its stroke row."""
    names = stage.names
    return f"force bound of {names[k]}" if k < 4 else f"stroke row of {names[k - 4]}"


def _reach_gaps(d: _QPData) -> tuple[np.ndarray, np.ndarray]:
    """How far each row's bounds are beyond what the force box can reach [N], each (4,)."""
    lb, ub = d.bl[:4], d.bu[:4]
    reach_lo = np.minimum(d.G * lb, d.G * ub).sum(axis=1)
    reach_hi = np.maximum(d.G * lb, d.G * ub).sum(axis=1)
    return d.bl[4:] - reach_hi, reach_lo - d.bu[4:]
