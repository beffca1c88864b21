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


@dataclass(slots=True)
class AllocationResult:
    """The allocator's answer for one step, with its evidence.

    Attributes:
        found: the full QP (all constraints) was solved to optimality.
        u: motor forces [N], shape (4,); always finite and within the force bounds.
        wrench_residual: Jᵀu − w* [N, N, N·m], shape (3,).
        internal_force: nᵀu, the internal component of the commanded forces [N].
        active: which constraints are at a bound, shape (4 + m,): force bounds, then rows.
        solve_time: wall time of the solver call(s) [s].
        status: ``"optimal"``, ``"relaxed_rows"`` (stroke rows relaxed to what the force
            bounds allow) or ``"bounds_only"`` (stroke rows dropped).
        limited: any constraint is active, not counting fixed bounds (a failed actuator).
    """

    found: bool
    u: np.ndarray
    wrench_residual: np.ndarray
    internal_force: float
    active: np.ndarray
    solve_time: float
    status: str
    limited: bool = False


__all__ = ["BIG", "CHANGED_ALL", "CHANGED_G", "CHANGED_H", "AllocationProblem",
           "AllocationResult", "Constraint", "Objective"]
