"""Compiled safe command of the allocator: what a step applies without a verified solution.

:func:`safe_kernel` (DESIGN §6c) tries the full QP by the compiled Goldfarb–Idnani method,
then a braking problem, then zero force; each answer must pass the same check as a solver's
(the tolerances of :mod:`._kernels`). The ``SAFE_STAGE_*`` codes say which stage was applied,
the ``SAFE_PROVEN_*`` bits whether the bounds and rows admit any u.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._kernels import ABSENT, _finite, _tol
from .active_set import GI_INFEASIBLE, GI_OPTIMAL, gi_kernel

SAFE_TOL = 1e-9  # constraint tolerance of the safe command's active-set solve [N]

# -- the stage returned by safe_kernel ----------------------------------------------------------
SAFE_STAGE_EXACT = 0
SAFE_STAGE_BRAKING = 1
SAFE_STAGE_ZERO = 2
SAFE_STAGE_MASK = 3
SAFE_PROVEN_INFEASIBLE = 8  # bit: the bounds and rows admit no u
SAFE_PROVEN_FEASIBLE = 16  # bit: the bounds and rows admit some u
SAFE_TRACKING_WEIGHT = 1e-6  # weight of the original objective in the braking stage [-]


@njit(cache=True)
def _spd_inverse(H, out):  # pragma: no cover - compiled
    """H⁻¹ of a symmetric positive definite (4, 4) H by Cholesky; False if H is not SPD."""
    L = np.zeros((4, 4))
    for i in range(4):
        for j in range(i + 1):
            acc = H[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if not (acc > 1e-12 * (1.0 + abs(H[i, i]))) or not _finite(acc):
                    return False
                L[i, i] = np.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    for col in range(4):  # solve L Lᵀ x = e_col
        y = np.zeros(4)
        for i in range(4):
            acc = 1.0 if i == col else 0.0
            for k in range(i):
                acc -= L[i, k] * y[k]
            y[i] = acc / L[i, i]
        for i in range(3, -1, -1):
            acc = y[i]
            for k in range(i + 1, 4):
                acc -= L[k, i] * out[k, col]
            out[i, col] = acc / L[i, i]
    return True


@njit(cache=True)
def _within(x, G, sl, su):  # pragma: no cover - compiled
    """True when x (4,) meets sl ≤ (x, G x) ≤ su to the check tolerance."""
    for k in range(8):
        if k < 4:
            v = x[k]
        else:
            v = 0.0
            for j in range(4):
                v += G[k - 4, j] * x[j]
        if not _finite(v):
            return False
        if sl[k] > -ABSENT and sl[k] - v > _tol(v, sl[k]):
            return False
        if su[k] < ABSENT and v - su[k] > _tol(v, su[k]):
            return False
    return True


@njit(cache=True)
def safe_kernel(H, c, G, bl, bu, first, x, sl, su):  # pragma: no cover - compiled
    """The command applied when there is no verified solution (DESIGN §6c).

    Stages, tried in order from ``first``; the first whose answer passes the same check as
    a solver's (tolerances in the module docstring) is applied:

    0. the full QP solved by the compiled Goldfarb–Idnani method (exact, bounded): used
       after the backend failed or gave an answer that failed the check;
    1. braking: the force bounds, and each row widened just enough to admit zero force,
       [min(lo, 0), max(hi, 0)] — so a joint whose row demands braking (hi < 0: at or past
       its upper stop, or approaching it faster than its braking curve allows; lo > 0 the
       same towards the lower stop) is never accelerated towards that stop, and no other
       joint beyond what its row allows. Objective: each braking row G_i u as close as
       possible to its bound clipped to the row's reach over the force box (so the joint
       brakes as hard as the bounds allow), then the original objective with weight 1e-6
       (the wrench is tracked with what is left). Always feasible (u = 0 meets it when the
       force bounds contain 0);
    2. zero force, clipped to the force bounds (the answer for non-finite data, where the
       state and the request are unknown, and when stage 1 fails numerically).

    Args:
        H: Hessian, shape (4, 4).
        c: linear term, shape (4,).
        G: rows, shape (4, 4).
        bl: lower bounds of (u, G u) [N], shape (8,), not crossing (or ``first`` = 2).
        bu: upper bounds of (u, G u) [N], shape (8,).
        first: the first stage to try, 0, 1 or 2.
        x: output, the command [N], shape (4,).
        sl: work, a stage's lower bounds, shape (8,).
        su: work, a stage's upper bounds, shape (8,).

    Returns:
        SAFE_STAGE_EXACT, SAFE_STAGE_BRAKING or SAFE_STAGE_ZERO, plus (when stage 0 was
        tried) the bit SAFE_PROVEN_FEASIBLE or SAFE_PROVEN_INFEASIBLE: whether the bounds and
        rows admit any u (the point of the set nearest to 0, found by the same method).
    """
    hinv = np.empty((4, 4))
    proven = 0
    if first <= SAFE_STAGE_EXACT:
        if _spd_inverse(H, hinv) and gi_kernel(hinv, c, G, bl, bu, x,
                                               SAFE_TOL) == GI_OPTIMAL and _within(x, G, bl, bu):
            for k in range(4):
                x[k] = min(max(x[k], bl[k]), bu[k])
            return SAFE_STAGE_EXACT | SAFE_PROVEN_FEASIBLE
        # is the constraint set itself empty? (the nearest point to 0: benign numerics)
        for i in range(4):
            for j in range(4):
                hinv[i, j] = 1.0 if i == j else 0.0
        flag = gi_kernel(hinv, np.zeros(4), G, bl, bu, x, SAFE_TOL)
        if flag == GI_INFEASIBLE:
            proven = SAFE_PROVEN_INFEASIBLE
        elif flag == GI_OPTIMAL and _within(x, G, bl, bu):
            proven = SAFE_PROVEN_FEASIBLE
    if first <= SAFE_STAGE_BRAKING:
        h1 = np.empty((4, 4))
        c1 = np.empty(4)
        for i in range(4):
            c1[i] = SAFE_TRACKING_WEIGHT * c[i]
            for j in range(4):
                h1[i, j] = SAFE_TRACKING_WEIGHT * H[i, j]
        for k in range(4):
            sl[k], su[k] = bl[k], bu[k]
        for i in range(4):
            lo, hi = bl[4 + i], bu[4 + i]
            new_lo, new_hi = min(lo, 0.0), max(hi, 0.0)
            if hi < 0.0 or lo > 0.0:  # a braking row: hard no-push side, soft target
                reach_lo = reach_hi = 0.0
                for j in range(4):
                    a, b = G[i, j] * bl[j], G[i, j] * bu[j]
                    reach_lo += min(a, b)
                    reach_hi += max(a, b)
                if hi < 0.0:
                    new_hi = 0.0
                    target = max(hi, reach_lo)
                else:
                    target = min(lo, reach_hi)
                if lo > 0.0:
                    new_lo = 0.0
                for j in range(4):
                    c1[j] -= 2.0 * target * G[i, j]
                    for k in range(4):
                        h1[j, k] += 2.0 * G[i, j] * G[i, k]
            sl[4 + i], su[4 + i] = new_lo, new_hi
        if _spd_inverse(h1, hinv) and gi_kernel(hinv, c1, G, sl, su, x,
                                                SAFE_TOL) == GI_OPTIMAL and _within(x, G, sl,
                                                                                    su):
            for k in range(4):
                x[k] = min(max(x[k], bl[k]), bu[k])
            return SAFE_STAGE_BRAKING | proven
    for k in range(4):
        x[k] = min(max(0.0, bl[k]), bu[k]) if bl[k] <= bu[k] else 0.0
    return SAFE_STAGE_ZERO | proven


__all__ = ["SAFE_PROVEN_FEASIBLE", "SAFE_PROVEN_INFEASIBLE", "SAFE_STAGE_BRAKING",
           "SAFE_STAGE_EXACT", "SAFE_STAGE_MASK", "SAFE_STAGE_ZERO", "SAFE_TOL",
           "SAFE_TRACKING_WEIGHT", "safe_kernel"]
