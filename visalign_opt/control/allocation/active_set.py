"""A compiled Goldfarb–Idnani dual active-set solver for the 4-variable allocation QP.

Goldfarb & Idnani (1983): start from the unconstrained minimum u = −H⁻¹c and add the most
violated constraint, dropping active ones whose multiplier would turn negative, until every
constraint holds. The problem here is tiny (4 variables, 8 two-sided bounds), so the kernel
works on small dense arrays and nothing persists between calls but H⁻¹. It is exact (it agrees
with quadprog) and reports an infeasible problem as such, where DAQP and OSQP warm-started on
contradictory rows may return "optimal" (DESIGN §6c).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ...exceptions import ParameterError
from .problem import CHANGED_ALL, CHANGED_H

#: return codes of :func:`gi_kernel`
GI_OPTIMAL = 1
GI_INFEASIBLE = -1
GI_NO_PROGRESS = -2


@njit(cache=True)
def gi_kernel(hinv, lin, G, bl, bu, x, tol):  # pragma: no cover - compiled
    """Goldfarb–Idnani dual active-set method for the 4-variable allocation QP.

    min ½uᵀHu + cᵀu s.t. bl ≤ (u, G u) ≤ bu. Each two-sided bound k gives two one-sided
    constraints 2k (nᵀu ≥ bl[k]) and 2k + 1 (−nᵀu ≥ −bu[k]); bounds with bl = bu are
    equalities (added first, never dropped); ``|bound|`` ≥ 1e19 is absent.

    Args:
        hinv: H⁻¹, shape (4, 4).
        lin: the linear term c, shape (4,).
        G: row matrix, shape (4, 4).
        bl: lower bounds of (u, G u), shape (8,).
        bu: upper bounds of (u, G u), shape (8,).
        x: output, the minimiser, shape (4,).
        tol: accepted constraint violation [N].

    Returns:
        :data:`GI_OPTIMAL`, :data:`GI_INFEASIBLE` or :data:`GI_NO_PROGRESS`.
    """
    nv = 4
    normals = np.zeros((16, nv))
    rhs = np.zeros(16)
    usable = np.zeros(16, dtype=np.bool_)
    for k in range(8):
        for side in range(2):
            c = 2 * k + side
            sign = 1.0 if side == 0 else -1.0
            bound = bl[k] if side == 0 else bu[k]
            for j in range(nv):
                normals[c, j] = sign * ((1.0 if j == k else 0.0) if k < 4 else G[k - 4, j])
            rhs[c] = sign * bound
            usable[c] = abs(bound) < 1e19
    for i in range(nv):
        acc = 0.0
        for j in range(nv):
            acc -= hinv[i, j] * lin[j]
        x[i] = acc
    act = np.empty(nv, dtype=np.int64)
    lam = np.zeros(nv)
    in_set = np.zeros(16, dtype=np.bool_)
    hn = np.empty(nv)
    z = np.empty(nv)
    r = np.empty(nv)
    hN = np.empty((nv, nv))
    S = np.empty((nv, nv))
    na = 0
    neq = 0
    for _outer in range(64):
        # choose the constraint to add: pending equalities first, then the most violated
        p = -1
        equality = False
        for k in range(8):
            if bl[k] == bu[k] and usable[2 * k] and not in_set[2 * k]:
                p, equality = 2 * k, True
                break
        if p < 0:
            worst = -tol
            for c in range(16):
                if usable[c] and not in_set[c] and not (bl[c // 2] == bu[c // 2]):
                    s = -rhs[c]
                    for j in range(nv):
                        s += normals[c, j] * x[j]
                    if s < worst:
                        worst, p = s, c
        if p < 0:
            return GI_OPTIMAL
        lam_p = 0.0
        added = False
        for _inner in range(16):
            # primal direction z = H n − H N r with r = (NᵀHN)⁻¹ NᵀH n (dual direction)
            for i in range(nv):
                acc = 0.0
                for j in range(nv):
                    acc += hinv[i, j] * normals[p, j]
                hn[i] = acc
            for a in range(na):
                for i in range(nv):
                    acc = 0.0
                    for j in range(nv):
                        acc += hinv[i, j] * normals[act[a], j]
                    hN[i, a] = acc
            for a in range(na):
                acc = 0.0
                for i in range(nv):
                    acc += normals[act[a], i] * hn[i]
                r[a] = acc
                for b in range(na):
                    acc = 0.0
                    for i in range(nv):
                        acc += normals[act[a], i] * hN[i, b]
                    S[a, b] = acc
            # Cholesky solve S r = NᵀH n (S is SPD: active normals are independent)
            for a in range(na):
                for b in range(a + 1):
                    acc = S[a, b]
                    for c2 in range(b):
                        acc -= S[a, c2] * S[b, c2]
                    if a == b:
                        if acc <= 1e-14 * (1.0 + abs(S[a, a])):
                            return GI_NO_PROGRESS
                        S[a, a] = np.sqrt(acc)
                    else:
                        S[a, b] = acc / S[b, b]
            for a in range(na):
                acc = r[a]
                for b in range(a):
                    acc -= S[a, b] * r[b]
                r[a] = acc / S[a, a]
            for a in range(na - 1, -1, -1):
                acc = r[a]
                for b in range(a + 1, na):
                    acc -= S[b, a] * r[b]
                r[a] = acc / S[a, a]
            zn = 0.0
            nhn = 0.0
            for i in range(nv):
                acc = hn[i]
                for a in range(na):
                    acc -= hN[i, a] * r[a]
                z[i] = acc
                zn += acc * normals[p, i]
                nhn += hn[i] * normals[p, i]
            # partial (dual) step: the first inequality multiplier to reach zero
            t1 = np.inf
            drop = -1
            for a in range(neq, na):
                if r[a] > 1e-14 and lam[a] / r[a] < t1:
                    t1, drop = lam[a] / r[a], a
            s_p = -rhs[p]
            for j in range(nv):
                s_p += normals[p, j] * x[j]
            t2 = np.inf if abs(zn) <= 1e-12 * abs(nhn) else -s_p / zn
            if equality:
                t1, drop = np.inf, -1  # an equality is added with a full step of any sign
            t = min(t1, t2)
            if t == np.inf:
                return GI_INFEASIBLE
            if t2 != np.inf:
                for i in range(nv):
                    x[i] += t * z[i]
            for a in range(na):
                lam[a] -= t * r[a]
            lam_p += t
            if t2 <= t1:
                act[na], lam[na] = p, lam_p
                in_set[p] = True
                if equality:
                    if na > neq:  # keep equalities first in the active list
                        act[neq], act[na] = act[na], act[neq]
                        lam[neq], lam[na] = lam[na], lam[neq]
                    neq += 1
                na += 1
                added = True
                break
            in_set[act[drop]] = False
            for a in range(drop, na - 1):
                act[a], lam[a] = act[a + 1], lam[a + 1]
            na -= 1
        if not added:
            return GI_NO_PROGRESS
    return GI_NO_PROGRESS


class ActiveSetBackend:
    """The compiled Goldfarb–Idnani solver as a backend (exact; see the module docstring).

    Nothing persists but H⁻¹, recomputed only when H changed; no warm start is needed
    (the method starts from the unconstrained minimum and adds violated constraints). Every
    call is bounded by the kernel's fixed loop limits (64 additions, 16 drops each).

    Args:
        n: number of variables (must be 4).
        m: number of two-sided rows (must be 4).
        time_limit: accepted for a uniform interface and ignored (no clock is needed).
        **settings: ``tol``, the accepted constraint violation [N] (default 1e-9).
    """

    exact = True

    def __init__(self, n: int, m: int, *, time_limit: float | None = None,
                 **settings: Any) -> None:
        if n != 4 or m != 4:
            raise ParameterError("the active-set backend is specialised to 4 variables and "
                                 "4 rows", name="backend", value="active-set")
        unknown = sorted(set(settings) - {"tol"})
        if unknown:
            raise ParameterError(f"unknown active-set settings {unknown}; available: tol",
                                 name="settings", value=unknown)
        self._tol = float(settings.get("tol", 1e-9))
        self._hinv = np.eye(4)
        self._x = np.zeros(4)
        self.last_status = "solved"

    def reset(self) -> None:
        """Nothing to forget (no warm start; H⁻¹ follows the ``changed`` hint)."""

    def solve(self, H, c, G, bl, bu, changed=CHANGED_ALL):  # noqa: D102 - see QPBackend
        if changed & CHANGED_H:
            try:
                self._hinv = np.linalg.inv(H)
            except np.linalg.LinAlgError:  # a singular H: no solve possible
                self.last_status = "failed"
                return None
        flag = gi_kernel(self._hinv, c, G, bl, bu, self._x, self._tol)
        if flag == GI_OPTIMAL:
            self.last_status = "solved"
            return self._x.copy()
        self.last_status = "infeasible" if flag == GI_INFEASIBLE else "failed"
        return None


__all__ = ["GI_INFEASIBLE", "GI_NO_PROGRESS", "GI_OPTIMAL", "ActiveSetBackend", "gi_kernel"]
