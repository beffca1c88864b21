"""The allocator's preallocated QP data, and which of its matrices changed.

:class:`_QPData` holds one QP's arrays, bounds stacked DAQP-style (bl ≤ (u, G u) ≤ bu); the
allocator keeps one for the live per-step problem and one for a recorded problem it is asked
to solve. :func:`_differ` gives the backend's hint of what changed between two of them.
"""

from __future__ import annotations

import numpy as np

from .problem import BIG, CHANGED_G, CHANGED_H, AllocationProblem, Constraint, Objective


class _QPData:
    """One QP's preallocated data, bounds stacked DAQP-style: bl ≤ (u, G u) ≤ bu.

    Attributes:
        H: Hessian, shape (4, 4).
        c: linear term, shape (4,).
        G: stroke rows, shape (4, 4).
        bl: lower bounds of (u, G u) [N], shape (8,).
        bu: upper bounds of (u, G u) [N], shape (8,).
        jac: J at the estimated pose, shape (4, 3).
        n: the unit internal mode, shape (4,).
        wrench: desired wrench w* [N, N, N·m], shape (3,).
        target: commanded internal force f* [N].
    """

    __slots__ = ("H", "c", "G", "bl", "bu", "jac", "n", "wrench", "target")

    def __init__(self, lb: np.ndarray, ub: np.ndarray) -> None:
        # zeros, not empty: the fill kernel writes H and G only where they differ from their
        # previous values, so a NaN left in recycled memory would never be overwritten
        self.H = np.zeros((4, 4))
        self.c = np.zeros(4)
        self.G = np.zeros((4, 4))
        self.bl = np.concatenate([lb, np.full(4, -BIG)])
        self.bu = np.concatenate([ub, np.full(4, BIG)])
        self.jac = np.zeros((4, 3))
        self.n = np.zeros(4)
        self.wrench = np.zeros(3)
        self.target = 0.0

    def problem(self) -> AllocationProblem:
        """A copy of the data as an :class:`AllocationProblem`."""
        return AllocationProblem(
            Objective(self.H.copy(), self.c.copy()), self.bl[:4].copy(), self.bu[:4].copy(),
            Constraint(self.G.copy(), self.bl[4:].copy(), self.bu[4:].copy()),
            self.jac.copy(), self.n.copy(), self.wrench.copy(), self.target)


def _differ(a: _QPData, b: _QPData | AllocationProblem) -> int:
    """CHANGED_H / CHANGED_G bits for the H and G that differ between two QPs."""
    if isinstance(b, AllocationProblem):
        h, g = b.objective.H, b.rows.G
    else:
        h, g = b.H, b.G
    return ((0 if np.array_equal(a.H, h) else CHANGED_H)
            | (0 if np.array_equal(a.G, g) else CHANGED_G))
