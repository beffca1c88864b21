"""The allocation QP's data and answer: typed pairs, one step's problem and its result.

Problem (DESIGN §6), with u the four motor forces [N]::

    min_u  ½ uᵀ H u + cᵀ u   s.t.   lb ≤ u ≤ ub,   lo ≤ G u ≤ hi

built by :meth:`RedundantAllocator.build
<visalign_opt.control.allocation.RedundantAllocator.build>` and solvable by any QP solver
(the tests solve it with quadprog).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

#: stands for an absent bound [N]; every backend accepts it as finite
BIG = 1e20

#: bits of the "changed" hint the allocator gives its backend: H, resp. G, changed since the
#: backend last saw them
CHANGED_H = 1
CHANGED_G = 2
CHANGED_ALL = CHANGED_H | CHANGED_G


class Objective(NamedTuple):
    """A quadratic cost ½ uᵀ H u + cᵀ u.

    Attributes:
        H: Hessian [cost/N²], shape (4, 4), symmetric positive definite.
        c: linear term [cost/N], shape (4,).
    """

    H: np.ndarray
    c: np.ndarray


class Constraint(NamedTuple):
    """Two-sided linear rows lo ≤ G u ≤ hi (rows scaled to newtons).

    Attributes:
        G: row matrix, shape (m, 4), unit-norm rows.
        lo: lower bounds [N], shape (m,).
        hi: upper bounds [N], shape (m,).
    """

    G: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class AllocationProblem:
    """One step's QP data, inspectable and solvable by any QP solver.

    Attributes:
        objective: ½ uᵀ H u + cᵀ u.
        lb: lower force bounds [N], shape (4,).
        ub: upper force bounds [N], shape (4,).
        rows: stroke / velocity rows (absent bounds are ±1e20).
        jacobian: J = dq/dp at the estimated pose, shape (4, 3).
        internal_mode: unit n with Jᵀn = 0, shape (4,).
        wrench: desired platform wrench w* [N, N, N·m], shape (3,).
        internal_target: commanded internal force f* [N].
    """

    objective: Objective
    lb: np.ndarray
    ub: np.ndarray
    rows: Constraint
    jacobian: np.ndarray
    internal_mode: np.ndarray
    wrench: np.ndarray
    internal_target: float


#: the result statuses: why an allocation was or was not found (see :class:`AllocationResult`)
STATUS_OPTIMAL = "optimal"
STATUS_NONFINITE = "nonfinite_input"
STATUS_CONTRADICTORY = "contradictory_rows"
STATUS_INFEASIBLE = "infeasible_rows"
STATUS_SOLVER_FAILED = "solver_failed"
STATUS_UNVERIFIED = "unverified"
STATUSES = (STATUS_OPTIMAL, STATUS_NONFINITE, STATUS_CONTRADICTORY, STATUS_INFEASIBLE,
            STATUS_SOLVER_FAILED, STATUS_UNVERIFIED)

#: the safe commands applied when no verified solution exists (see :class:`AllocationResult`)
SAFE_EXACT = "active_set_qp"
SAFE_BRAKING = "braking"
SAFE_ZERO = "zero_force"


@dataclass(slots=True)
class AllocationResult:
    """The allocator's answer for one step, with its evidence.

    ``found`` is True only for a *verified* solution: the backend reported success and the
    returned u was checked (finite; within the force bounds to 1 mN + 1e-6 relative, then
    clipped onto them; every stroke / velocity row within 1 mN + 1e-6 of
    max(``|G u|``, ``|bound|``)).
    Otherwise ``u`` is the safe command named by ``safe_command`` and ``status`` says why.

    Attributes:
        found: a verified solution of the full QP (all constraints).
        u: motor forces [N], shape (4,); always finite and within the force bounds.
        wrench_residual: Jᵀu − w* [N, N, N·m], shape (3,); None when it is not a number
            (a request that was not finite).
        internal_force: nᵀu, the internal component of the commanded forces [N]; None when
            it is not a number (a pose that was not finite). A result never holds NaN.
        active: which constraints are at a bound, shape (4 + m,): force bounds, then rows.
        solve_time: wall time of the solver call(s) and checks [s].
        status: ``"optimal"`` (found), or why not: ``"nonfinite_input"`` (NaN, inf or complex
            values in the request or in the QP data made from it; the solver is not called),
            ``"contradictory_rows"`` (a lower bound above its upper bound; not called),
            ``"infeasible_rows"`` (a row the force bounds cannot meet, found before the call,
            or the solver's own infeasibility verdict), ``"solver_failed"`` (the solver
            stopped without a solution: iteration or time limit, numerical failure, or its
            error) or ``"unverified"`` (the solver claimed a solution that failed the check).
        limited: any constraint is active, not counting fixed bounds (a failed actuator).
        safe_command: ``""`` when found; else the command applied (the first that passes
            the same check), see :func:`~visalign_opt.control.allocation._safe_kernel.safe_kernel`:
            ``"active_set_qp"`` (after a backend failure or a rejected answer: the full QP
            solved by the compiled active-set method), ``"braking"`` (force bounds; each
            stroke row widened just enough to admit zero force, so no joint is accelerated
            towards a stop its row is braking it from; those rows pushed as far towards
            their bounds as the force bounds allow; then the wrench tracked with what is
            left) or ``"zero_force"`` (zero, clipped to the force bounds: for non-finite
            data, or if the braking problem fails numerically).
        detail: a one-line explanation (the solver's status, the violated constraint), or
            ``""``.
    """

    found: bool
    u: np.ndarray
    wrench_residual: np.ndarray | None
    internal_force: float | None
    active: np.ndarray
    solve_time: float
    status: str
    limited: bool = False
    safe_command: str = ""
    detail: str = ""


def failure_numbers(jac: np.ndarray, n: np.ndarray, wrench: np.ndarray,
                    u: np.ndarray) -> tuple[np.ndarray | None, float | None]:
    """(Jᵀu − w*, nᵀu) of the safe command ``u`` of a failed step, each None if not finite.

    Args:
        jac: J, shape (4, 3).
        n: the unit internal mode, shape (4,).
        wrench: the requested wrench [N, N, N·m], shape (3,).
        u: the safe command [N], shape (4,) (finite).
    """
    with np.errstate(invalid="ignore", over="ignore"):
        residual = jac.T @ u - wrench
        internal = float(n @ u)
    return (residual if np.all(np.isfinite(residual)) else None,
            internal if np.isfinite(internal) else None)


__all__ = ["BIG", "CHANGED_ALL", "CHANGED_G", "CHANGED_H", "SAFE_BRAKING", "SAFE_EXACT",
           "SAFE_ZERO", "STATUSES", "STATUS_CONTRADICTORY", "STATUS_INFEASIBLE",
           "STATUS_NONFINITE", "STATUS_OPTIMAL", "STATUS_SOLVER_FAILED", "STATUS_UNVERIFIED",
           "AllocationProblem", "AllocationResult", "Constraint", "Objective",
           "failure_numbers"]
