"""The per-step redundant-actuation QP: four motor forces for a three-DOF platform wrench.

Each control period the allocator solves (DESIGN §6)::

    min_u   ‖Jᵀu − w*‖²_W  +  ρ (nᵀu − f*)²  +  ε ‖u − u_prev‖²
    s.t.    lb ≤ u ≤ ub                          force limits (failed actuator: [0, 0])
            v_lo ≤ q̇ + dt·A u ≤ v_hi              stroke (braking distance + discrete CBF)
                                                 and optional joint-velocity limits

with J the (4, 3) Jacobian dq/dp, n the unit null vector of Jᵀ (the internal-force mode),
w* the desired platform wrench [N, N, N·m] and f* the commanded internal force [N]
(0 minimises it, > 0 is a backlash-removing preload). A = J M⁻¹ Jᵀ maps motor forces to
joint accelerations through the rigid task-space inertia M = M_p + Jᵀ diag(m) J.

Scaling (DESIGN §6 measured facts): W weights wrench component k by 1/‖J[:, k]‖² at the
current pose, so that JWJᵀ is (for the paper's orthogonal columns exactly) the projector onto
range(J): the Hessian is well conditioned and, for the paper's stage, constant (the solver
then refactors nothing between steps); stroke rows are divided by their norms so they are in
newtons. P is refreshed when an entry moved by more than 1e-12 and the unit-norm stroke rows
when an entry moved by more than 1e-6 (the braking prediction is then off by at most
1e-6 relative, far below its neglect of friction), so the solver refactors rarely.

Weights: ρ = 0.01 by default (not DESIGN §6's ρ = 2 that makes the Hessian 2I): the internal
force is a secondary objective, so when a force bound binds, or an actuator has failed, the
wrench is tracked first. The Hessian's condition number is then ~100, harmless for the exact
active-set backends; OSQP runs at eps 1e-9.

The QP is built once; each step overwrites preallocated arrays, updates a persistent solver
and warm-starts it. Backends: ``"daqp"`` (persistent ``daqp.Model``, the default),
``"osqp"`` (persistent ``osqp.OSQP``, ``update`` + warm start) and ``"qpsolvers:NAME"``
(``qpsolvers.solve_qp`` with any installed solver, called afresh each step, for comparison).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from .._validate import as_array, finite, positive
from ..exceptions import AllocationInfeasible, InputError, ParameterError
from ..pose import Pose2D
from ..params import PlantParams
from ..stage import Stage
from ..stage.kinematics import signed_minors

_BIG = 1e20  # stands for an absent bound [N]; every backend accepts it as finite
_ACTIVE_TOL = 1e-6  # a constraint within this of its bound [N] is reported active
_P_TOL = 1e-12  # Hessian entries are refreshed when they moved by more than this
_G_TOL = 1e-6  # unit-norm stroke-row entries are refreshed when they moved by more than this


class Objective(NamedTuple):
    """A quadratic cost ½ uᵀ P u + qᵀ u.

    Attributes:
        P: Hessian [1/N²·cost], shape (4, 4), symmetric positive definite.
        q: linear term, shape (4,).
    """

    P: np.ndarray
    q: np.ndarray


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
        objective: ½ uᵀ P u + qᵀ u.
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


# -- backends ------------------------------------------------------------------------------
class _Backend:
    """A persistent solver for the fixed-structure QP.

    Data convention (DAQP's): ``bl ≤ (u, G u) ≤ bu`` with ``bl``, ``bu`` of length n + m,
    the first n entries simple bounds on u, the rest bounds on the rows of G.
    """

    exact = True

    def solve(self, P: np.ndarray, q: np.ndarray, G: np.ndarray, bl: np.ndarray,
              bu: np.ndarray, changed: int = 3) -> np.ndarray | None:
        """Return the minimiser, or None when the solver reports failure.

        ``changed`` is a hint: bit 1 set when P changed since the last call, bit 2 for G.
        """
        raise NotImplementedError


class _DaqpBackend(_Backend):
    """DAQP, a dual active-set solver: ``daqp.Model`` set up once, ``update`` per step."""

    def __init__(self, n: int, m: int) -> None:
        import daqp

        self._model = daqp.Model()
        self._sense = np.zeros(n + m, dtype=np.int32)
        self._ready = False

    def solve(self, P, q, G, bl, bu, changed=3):  # noqa: D102 - see _Backend
        if self._ready:
            self._model.update(H=P if changed & 1 else None, f=q, A=G if changed & 2 else None,
                               bupper=bu, blower=bl)
        else:
            self._model.setup(P, q, G, bu, bl, self._sense)
            settings = self._model.settings
            settings.update(eps_prox=0.0, primal_tol=1e-9)  # H is positive definite
            self._model.settings = settings
            self._ready = True
        x, _, flag, _ = self._model.solve()
        if flag < 1:
            self._ready = False  # rebuild the workspace after a failure
            return None
        return np.array(x)


class _OsqpBackend(_Backend):
    """OSQP set up once (dense sparsity pattern kept fixed), then ``update`` + warm start."""

    exact = False

    def __init__(self, n: int, m: int, **settings: Any) -> None:
        import osqp
        import scipy.sparse as sparse

        self._n = n
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        self._p_idx = (rows[order], cols[order])
        p_pattern = sparse.csc_matrix((np.ones(order.size), self._p_idx), shape=(n, n))
        a_pattern = sparse.csc_matrix(np.ones((n + m, n)))
        self._a = np.zeros((n + m, n), order="F")
        self._a[:n] = np.eye(n)
        # a fixed rho-update interval: OSQP's default (0) derives it from the measured set-up
        # time, which makes the iterates, and so the answers, differ from run to run
        opts = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": False, "warm_starting": True,
                "verbose": False, "max_iter": 20000, "adaptive_rho_interval": 25}
        opts.update(settings)
        self._solver = osqp.OSQP()
        self._solver.setup(P=p_pattern, q=np.zeros(n), A=a_pattern, l=-np.ones(n + m),
                           u=np.ones(n + m), **opts)

    def solve(self, P, q, G, bl, bu, changed=3):  # noqa: D102 - see _Backend
        self._a[self._n:] = G
        self._solver.update(q=q, l=bl, u=bu, Px=P[self._p_idx], Ax=self._a.ravel(order="F"))
        res = self._solver.solve(raise_error=False)
        if res.info.status_val not in (1, 2):  # solved, solved inaccurate
            return None
        return np.array(res.x)


class _QpsolversBackend(_Backend):
    """``qpsolvers.solve_qp`` called afresh every step (what a naive loop does)."""

    def __init__(self, solver: str, n: int, **settings: Any) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ParameterError(
                f"qpsolvers solver {solver!r} is not installed; available: "
                f"{', '.join(qpsolvers.available_solvers)}", name="backend", value=solver)
        self._solve_qp = qpsolvers.solve_qp
        self._solver = solver
        self._n = n
        self._sparse = solver not in qpsolvers.dense_solvers
        defaults = {"osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": False,
                             "adaptive_rho_interval": 25},
                    "proxqp": {"eps_abs": 1e-10}}
        self._settings = {**defaults.get(solver, {}), **settings}
        self.exact = solver in ("daqp", "quadprog", "proxqp")

    def solve(self, P, q, G, bl, bu, changed=3):  # noqa: D102 - see _Backend
        n = self._n
        lo, hi = bl[n:], bu[n:]
        keep_hi, keep_lo = hi < _BIG, lo > -_BIG
        g = np.vstack([G[keep_hi], -G[keep_lo]])
        h = np.concatenate([hi[keep_hi], -lo[keep_lo]])
        if self._sparse:
            import scipy.sparse as sparse

            P, g = sparse.csc_matrix(P), sparse.csc_matrix(g)
        with warnings.catch_warnings():
            # qpsolvers calls OSQP's solve() without raise_error, which OSQP 1.x warns about
            warnings.filterwarnings("ignore", "The default value of raise_error",
                                    PendingDeprecationWarning)
            x = self._solve_qp(P, q, g if h.size else None, h if h.size else None, lb=bl[:n],
                               ub=bu[:n], solver=self._solver, **self._settings)
        return None if x is None else np.asarray(x, dtype=float)


@njit(cache=True)
def _gi_kernel(hinv, q, G, bl, bu, x, tol):  # pragma: no cover - compiled
    """Goldfarb–Idnani dual active-set method for the 4-variable allocation QP.

    min ½uᵀPu + qᵀu s.t. bl ≤ (u, G u) ≤ bu, with ``hinv`` = P⁻¹. Each two-sided bound k
    gives two one-sided constraints 2k (nᵀu ≥ bl[k]) and 2k + 1 (−nᵀu ≥ −bu[k]); bounds with
    bl = bu are equalities (added first, never dropped); |bound| ≥ 1e19 is absent.
    Writes the minimiser to ``x``; returns 1 (optimal), −1 (infeasible) or −2 (no progress).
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
            acc -= hinv[i, j] * q[j]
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
            return 1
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
                            return -2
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
                return -1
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
            return -2
    return -2


class _ActiveSetBackend(_Backend):
    """A compiled Goldfarb–Idnani dual active-set solver for this 4-variable QP (exact).

    Nothing persists but P⁻¹, recomputed only when P changed; no warm start is needed
    (the method starts from the unconstrained minimum and adds violated constraints).
    """

    def __init__(self, n: int, m: int) -> None:
        if n != 4 or m != 4:
            raise ParameterError("the active-set backend is specialised to 4 variables and "
                                 "4 rows", name="backend", value="active-set")
        self._hinv = np.eye(4)
        self._x = np.zeros(4)

    def solve(self, P, q, G, bl, bu, changed=3):  # noqa: D102 - see _Backend
        if changed & 1:
            self._hinv = np.linalg.inv(P)
        flag = _gi_kernel(self._hinv, q, G, bl, bu, self._x, 1e-9)
        return self._x.copy() if flag == 1 else None


BACKENDS = ("daqp", "active-set", "osqp", "qpsolvers:osqp", "qpsolvers:daqp", "qpsolvers:quadprog",
            "qpsolvers:proxqp")


def make_backend(name: str, n: int = 4, m: int = 4, **settings: Any) -> _Backend:
    """Build a backend: ``"daqp"``, ``"active-set"``, ``"osqp"`` or ``"qpsolvers:SOLVER"``.

    Args:
        name: backend name; a bare qpsolvers solver name (``"quadprog"``) also works.
        n: number of variables.
        m: number of two-sided rows.
        **settings: solver settings passed through (OSQP and qpsolvers backends).

    Raises:
        ParameterError: unknown or uninstalled solver.
    """
    if not isinstance(name, str):
        raise ParameterError(f"backend must be a name, got {name!r}", name="backend", value=name)
    if name == "daqp":
        return _DaqpBackend(n, m)
    if name == "osqp":
        return _OsqpBackend(n, m, **settings)
    if name == "active-set":
        return _ActiveSetBackend(n, m)
    solver = name.split(":", 1)[1] if name.startswith("qpsolvers:") else name
    return _QpsolversBackend(solver, n, **settings)


# -- compiled per-step kernels ----------------------------------------------------------------
@njit(cache=True)
def _fill_kernel(phi, wrench, target, q, qd, rows_on, geo, w, mass_c, cfg, u_prev,
                 jac, n, P, qv, G, bl, bu, scratch):  # pragma: no cover - compiled
    """Write one step's QP data in place (see RedundantAllocator._fill for the maths).

    geo rows: col0, col90, null0, null90 (4 each); cfg: rho, eps, sign, m_p, I_p, room,
    brake_accel, rate/dt, dt, velocity limit (inf if none); scratch: (4, 4) work array.
    """
    c, s = np.cos(phi), np.sin(phi)
    nn = 0.0
    for i in range(4):
        jac[i, 2] = c * geo[0, i] + s * geo[1, i]
        n[i] = c * geo[2, i] + s * geo[3, i]
        nn += n[i] * n[i]
    scale = cfg[2] / np.sqrt(nn)
    for i in range(4):
        n[i] *= scale
    for k in range(3):  # W: 1/‖J[:, k]‖² at this pose (k < 2: the constant axis columns)
        col = 0.0
        for i in range(4):
            col += jac[i, k] * jac[i, k]
        w[k] = 1.0 / col
    rho, eps = cfg[0], cfg[1]
    changed = 0
    for i in range(4):
        jw_w = 0.0
        for k in range(3):
            jw_w += jac[i, k] * w[k] * wrench[k]
        qv[i] = -2.0 * (jw_w + rho * target * n[i] + eps * u_prev[i])
        for j in range(4):
            acc = 0.0
            for k in range(3):
                acc += jac[i, k] * w[k] * jac[j, k]
            value = 2.0 * (acc + rho * n[i] * n[j] + (eps if i == j else 0.0))
            if abs(value - P[i, j]) > _P_TOL:
                changed |= 1
                P[i, j] = value
    if not rows_on:
        for i in range(4):
            for j in range(4):
                if G[i, j] != 0.0:
                    changed |= 2
                    G[i, j] = 0.0
            bl[4 + i] = -_BIG
            bu[4 + i] = _BIG
        return changed
    # task inertia M = diag(m_p, m_p, I_p) + Jᵀ diag(m_c) J, A = J M⁻¹ Jᵀ
    m00, m11, m22 = cfg[3], cfg[3], cfg[4]
    m01 = m02 = m12 = 0.0
    for i in range(4):
        mc = mass_c[i]
        m00 += mc * jac[i, 0] * jac[i, 0]
        m11 += mc * jac[i, 1] * jac[i, 1]
        m22 += mc * jac[i, 2] * jac[i, 2]
        m01 += mc * jac[i, 0] * jac[i, 1]
        m02 += mc * jac[i, 0] * jac[i, 2]
        m12 += mc * jac[i, 1] * jac[i, 2]
    c00, c01, c02 = m11 * m22 - m12 * m12, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11
    c11, c12, c22 = m00 * m22 - m02 * m02, m01 * m02 - m00 * m12, m00 * m11 - m01 * m01
    det = m00 * c00 + m01 * c01 + m02 * c02
    minv_jt = scratch  # rows 0-2: M⁻¹ Jᵀ (3, 4): M⁻¹ Jᵀ by the adjugate of the symmetric M
    for j in range(4):
        x, y, z = jac[j, 0], jac[j, 1], jac[j, 2]
        minv_jt[0, j] = (c00 * x + c01 * y + c02 * z) / det
        minv_jt[1, j] = (c01 * x + c11 * y + c12 * z) / det
        minv_jt[2, j] = (c02 * x + c12 * y + c22 * z) / det
    room, brake, rate, dt, vlim = cfg[5], cfg[6], cfg[7], cfg[8], cfg[9]
    for i in range(4):
        norm = 0.0
        for j in range(4):
            acc = 0.0
            for k in range(3):
                acc += jac[i, k] * minv_jt[k, j]
            minv_jt[3, j] = acc
            norm += acc * acc
        norm = np.sqrt(norm)
        for j in range(4):
            value = minv_jt[3, j] / norm
            if abs(value - G[i, j]) > _G_TOL:
                changed |= 2
                G[i, j] = value
        up, down = room - q[i], room + q[i]
        v_hi = min(np.sqrt(2.0 * brake * max(up, 0.0)), rate * up, vlim)
        v_lo = -min(np.sqrt(2.0 * brake * max(down, 0.0)), rate * down, vlim)
        bu[4 + i] = (v_hi - qd[i]) / (dt * norm)
        bl[4 + i] = (v_lo - qd[i]) / (dt * norm)
    return changed


@njit(cache=True)
def _post_kernel(u, jac, n, wrench, G, bl, bu, residual, active):  # pragma: no cover
    """Clip u to its bounds, fill the wrench residual and active flags.

    Returns (nᵀu, any constraint active); nᵀu is NaN when u is not finite.
    """
    for i in range(4):
        if not np.isfinite(u[i]):
            return np.nan, False
    for i in range(4):
        u[i] = min(max(u[i], bl[i]), bu[i])
    internal = 0.0
    for i in range(4):
        internal += n[i] * u[i]
    for k in range(3):
        acc = 0.0
        for i in range(4):
            acc += jac[i, k] * u[i]
        residual[k] = acc - wrench[k]
    for i in range(4):
        active[i] = (u[i] - bl[i] < _ACTIVE_TOL) or (bu[i] - u[i] < _ACTIVE_TOL)
        row = 0.0
        for j in range(4):
            row += G[i, j] * u[j]
        active[4 + i] = (row - bl[4 + i] < _ACTIVE_TOL) or (bu[4 + i] - row < _ACTIVE_TOL)
    limited = False
    for i in range(8):  # a fixed bound (failed actuator, lb = ub) does not count
        limited = limited or (active[i] and bl[i] != bu[i])
    return internal, limited


# -- the allocator -------------------------------------------------------------------------
class RedundantAllocator:
    """Per-step force allocation for a four-limb stage (built once, solved every period).

    Args:
        stage: the controller's nominal stage model (4 limbs).
        params: nominal plant parameters (masses and the force limit).
        dt: control period [s].
        backend: ``"daqp"`` (default), ``"osqp"`` or ``"qpsolvers:NAME"``.
        failed: indices (0..3) or names (``"X"``) of failed actuators: bounds [0, 0].
        reserve: force kept in reserve below the force limit [N].
        internal_weight: ρ relative to wrench tracking [-]; tracking wins when they conflict.
            Scaled by 1e-2 when an actuator has failed (the wrench then sets the internal
            force).
        smoothness: ε relative to wrench tracking [-].
        stroke_margin: distance kept from the ±stroke hard stop [m].
        brake_accel: joint deceleration the braking-distance bound assumes [m/s²].
        cbf_rate: discrete control-barrier rate γ in (0, 1]: per step the free distance to
            the limit may shrink by at most this fraction.
        velocity_limit: optional joint-speed limit [m/s].
        strict: raise :class:`AllocationInfeasible` instead of falling back.
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = 1e-3, *,
                 backend: str = "daqp", failed: Iterable[int | str] = (), reserve: float = 0.0,
                 internal_weight: float = 1e-2, smoothness: float = 1e-4,
                 stroke_margin: float = 20e-6, brake_accel: float = 5.0, cbf_rate: float = 0.2,
                 velocity_limit: float | None = None, strict: bool = False) -> None:
        if not isinstance(stage, Stage) or stage.n_limbs != 4:
            raise ParameterError("the allocator needs a 4-limb Stage", name="stage")
        params = PlantParams() if params is None else params
        self.stage = stage
        self.params = params
        self.dt = positive(dt, "dt")
        self.strict = bool(strict)
        self.failed = _failed_indices(failed, stage.names)
        reserve = positive(reserve, "reserve", allow_zero=True)
        umax = params.force_limit - reserve
        if umax <= 0:
            raise ParameterError(f"reserve must be below the force limit {params.force_limit} N",
                                 name="reserve", value=reserve)
        self.internal_weight = positive(internal_weight, "internal_weight", allow_zero=True)
        self.smoothness = positive(smoothness, "smoothness", allow_zero=True)
        margin = positive(stroke_margin, "stroke_margin", allow_zero=True)
        if margin >= stage.stroke:
            raise ParameterError("stroke_margin must be below the stroke", name="stroke_margin",
                                 value=stroke_margin)
        gamma = positive(cbf_rate, "cbf_rate")
        if gamma > 1.0:
            raise ParameterError("cbf_rate must be in (0, 1]", name="cbf_rate", value=cbf_rate)
        vlim = math.inf if velocity_limit is None else positive(velocity_limit,
                                                                 "velocity_limit")
        # Jacobian pieces: columns 1-2 are the fixed axes; column 3 = cos φ·j0 + sin φ·j90,
        # and the unnormalised null vector (signed 3x3 minors) is linear in column 3.
        jac0 = stage.jacobian(Pose2D())
        jac90 = stage.jacobian(Pose2D(0.0, 0.0, math.pi / 2))
        null0, null90 = signed_minors(jac0), signed_minors(jac90)
        self._geo = np.array([jac0[:, 2], jac90[:, 2], null0, null90])
        self._w = np.zeros(3)  # W, per step: 1/‖J col‖² per wrench component
        self._mass_c = np.full(4, params.carriage_mass)
        rho = self.internal_weight * (1e-2 if self.failed else 1.0)
        self._cfg = np.array([rho, self.smoothness, 1.0 if null0[0] > 0 else -1.0,
                              params.platform_mass, params.inertia, stage.stroke - margin,
                              positive(brake_accel, "brake_accel"), gamma / self.dt, self.dt,
                              vlim])
        self.backend_name = backend
        self._backend = make_backend(backend, 4, 4)
        # preallocated per-step data; bounds stacked DAQP-style: (u bounds, row bounds)
        self._jac = jac0.copy()
        self._n = np.zeros(4)
        # zeros, not empty: the fill kernel writes P only where it differs from its previous
        # value, so a NaN left in recycled memory would never be overwritten
        self._P = np.zeros((4, 4))
        self._qv = np.zeros(4)
        self._G = np.zeros((4, 4))
        self._bl = np.concatenate([np.full(4, -umax), np.full(4, -_BIG)])
        self._bu = np.concatenate([np.full(4, umax), np.full(4, _BIG)])
        for i in self.failed:
            self._bl[i] = self._bu[i] = 0.0
        self._wrench = np.zeros(3)
        self._target = 0.0
        self._changed = 3  # P and G changed since the backend last saw them
        self._zeros4 = np.zeros(4)
        self._scratch = np.zeros((4, 4))
        self.u_prev = np.zeros(4)
        _fill_kernel(0.0, self._wrench, 0.0, self._zeros4, self._zeros4, True, self._geo,
                     self._w, self._mass_c, self._cfg, self.u_prev, self._jac, self._n,
                     self._P, self._qv, self._G, self._bl.copy(), self._bu.copy(),
                     self._scratch)  # compile

    @property
    def force_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper motor-force bounds [N], each shape (4,)."""
        return self._bl[:4].copy(), self._bu[:4].copy()

    # -- public API ------------------------------------------------------------------------
    def reset(self, u_prev: object = None) -> None:
        """Forget the previous command (smoothness anchor); zeros unless given [N], (4,)."""
        self.u_prev = np.zeros(4) if u_prev is None else as_array(u_prev, "u_prev", (4,)).copy()

    def build(self, pose: Pose2D, wrench: object, *, internal_target: float = 0.0,
              q: object = None, qd: object = None) -> AllocationProblem:
        """Assemble the QP for one step without solving it (a copy of the solver data).

        Args:
            pose: estimated platform pose.
            wrench: desired platform wrench w* [N, N, N·m], shape (3,).
            internal_target: commanded internal force f* = nᵀu [N].
            q: estimated joint positions [m], shape (4,); with ``qd`` enables stroke rows.
            qd: estimated joint velocities [m/s], shape (4,).
        """
        self._fill(*self._checked(pose, wrench, internal_target, q, qd))
        return self._problem()

    def allocate(self, pose: Pose2D, wrench: object, *, internal_target: float = 0.0,
                 q: object = None, qd: object = None) -> AllocationResult:
        """Solve one step's allocation (see :meth:`build` for the arguments).

        Returns:
            The result; in lenient mode always finite forces within the bounds.

        Raises:
            AllocationInfeasible: in strict mode, when the QP has no solution (the problem is
                attached).
        """
        return self.allocate_fast(*self._checked(pose, wrench, internal_target, q, qd))

    def allocate_fast(self, phi: float, wrench: np.ndarray, internal_target: float,
                      q: np.ndarray | None, qd: np.ndarray | None) -> AllocationResult:
        """:meth:`allocate` without input validation, for the control loop's hot path.

        Args:
            phi: estimated platform rotation [rad].
            wrench: desired wrench [N, N, N·m], shape (3,), finite.
            internal_target: commanded internal force [N].
            q: joint positions [m], shape (4,), or None (no stroke rows).
            qd: joint velocities [m/s], shape (4,), or None.
        """
        self._fill(phi, wrench, internal_target, q, qd)
        return self._solve()

    def last_problem(self) -> AllocationProblem:
        """A copy of the QP data of the most recent :meth:`allocate` / :meth:`build`."""
        return self._problem()

    def solve_problem(self, problem: AllocationProblem) -> AllocationResult:
        """Solve a problem made by :meth:`build` (e.g. a recorded one) with this backend.

        The force bounds are the problem's; the smoothness anchor is not updated.
        """
        u_prev, bl, bu = self.u_prev, self._bl.copy(), self._bu.copy()
        self._changed |= ((0 if np.array_equal(problem.objective.P, self._P) else 1)
                          | (0 if np.array_equal(problem.rows.G, self._G) else 2))
        np.copyto(self._P, problem.objective.P)
        np.copyto(self._qv, problem.objective.q)
        np.copyto(self._G, problem.rows.G)
        self._bl[:4], self._bl[4:] = problem.lb, problem.rows.lo
        self._bu[:4], self._bu[4:] = problem.ub, problem.rows.hi
        np.copyto(self._jac, problem.jacobian)
        np.copyto(self._n, problem.internal_mode)
        np.copyto(self._wrench, problem.wrench)
        self._target = problem.internal_target
        try:
            return self._solve()
        finally:
            self.u_prev = u_prev
            self._bl[:], self._bu[:] = bl, bu

    # -- internals ---------------------------------------------------------------------------
    def _checked(self, pose, wrench, internal_target, q, qd):
        if not isinstance(pose, Pose2D):
            raise InputError(f"pose must be a Pose2D, got {type(pose).__name__}", name="pose")
        w = as_array(wrench, "wrench", (3,))
        f = finite(internal_target, "internal_target")  # [N]
        if (q is None) != (qd is None):
            raise InputError("q and qd must be given together (stroke rows need both)",
                             name="q")
        if q is not None:
            q = as_array(q, "q", (4,))
            qd = as_array(qd, "qd", (4,))
        return pose.phi, w, f, q, qd

    def _fill(self, phi: float, wrench: np.ndarray, target: float,
              q: np.ndarray | None, qd: np.ndarray | None) -> None:
        """Overwrite the preallocated QP data for this step.

        ½uᵀPu + qᵀu = ‖Jᵀu − w‖²_W + ρ(nᵀu − f)² + ε‖u − u_prev‖² + const. Stroke rows
        bound the next joint velocity q̇⁺ = q̇ + dt·A u, A = J M⁻¹ Jᵀ (rigid; friction
        neglected: it opposes motion, so the prediction over-estimates the approach speed),
        by min(√(2 a d), γ d / dt, v_max) with d the room left before stroke − margin.
        """
        self._wrench[:] = wrench
        self._target = target
        rows_on = q is not None
        zeros = self._zeros4
        self._changed |= _fill_kernel(phi, self._wrench, target, q if rows_on else zeros,
                     qd if rows_on else zeros, rows_on, self._geo, self._w, self._mass_c,
                     self._cfg, self.u_prev, self._jac, self._n, self._P, self._qv, self._G,
                     self._bl, self._bu, self._scratch)

    def _problem(self) -> AllocationProblem:
        return AllocationProblem(
            Objective(self._P.copy(), self._qv.copy()), self._bl[:4].copy(),
            self._bu[:4].copy(), Constraint(self._G.copy(), self._bl[4:].copy(),
                                            self._bu[4:].copy()),
            self._jac.copy(), self._n.copy(), self._wrench.copy(), self._target)

    def _solve(self) -> AllocationResult:
        t0 = time.perf_counter()
        status = "optimal"
        changed, self._changed = self._changed, 0
        try:
            u = self._backend.solve(self._P, self._qv, self._G, self._bl, self._bu, changed)
        except Exception as err:  # a foreign solver error is a failed solve here
            if self.strict:
                raise AllocationInfeasible(f"backend {self.backend_name!r} failed: {err}",
                                           problem=self._problem()) from err
            u = None
        residual = np.empty(3)
        active = np.empty(8, dtype=np.bool_)
        internal, limited = (math.nan, False) if u is None else _post_kernel(
            u, self._jac, self._n, self._wrench, self._G, self._bl, self._bu, residual, active)
        if math.isnan(internal):
            self._changed = 3
            if self.strict:
                raise AllocationInfeasible(
                    "allocation QP infeasible: the stroke/velocity rows cannot be met within "
                    "the force bounds (stage too fast near a stop?); use strict=False to get "
                    "the best force-feasible command", problem=self._problem())
            u, status = self._fallback()
            internal, limited = _post_kernel(u, self._jac, self._n, self._wrench, self._G,
                                             self._bl, self._bu, residual, active)
        solve_time = time.perf_counter() - t0
        assert u is not None  # a failed solve (u None, internal NaN) took the fallback above
        self.u_prev = u
        return AllocationResult(status == "optimal", u, residual, internal, active, solve_time,
                                status, limited)

    def _fallback(self) -> tuple[np.ndarray, str]:
        """Best force-feasible command: rows relaxed to what the box allows, else dropped."""
        G, lb, ub = self._G, self._bl[:4], self._bu[:4]
        reach_lo = np.minimum(G * lb, G * ub).sum(axis=1)
        reach_hi = np.maximum(G * lb, G * ub).sum(axis=1)
        relaxed = (np.concatenate([lb, np.minimum(self._bl[4:], reach_hi)]),
                   np.concatenate([ub, np.maximum(self._bu[4:], reach_lo)]))
        dropped = (np.concatenate([lb, np.full(4, -_BIG)]), np.concatenate([ub, np.full(4, _BIG)]))
        for (bl, bu), status in ((relaxed, "relaxed_rows"), (dropped, "bounds_only")):
            try:
                u = self._backend.solve(self._P, self._qv, G, bl, bu, 3)
            except Exception:  # noqa: BLE001 - try the next, weaker problem
                u = None
            if u is not None and np.all(np.isfinite(u)):
                return u, status
        # last resort, always defined: the previous command clipped to the bounds
        return np.clip(np.nan_to_num(self.u_prev), lb, ub), "bounds_only"


def _failed_indices(failed: Iterable[int | str], names: tuple[str, ...]) -> tuple[int, ...]:
    out = []
    for item in failed:
        if isinstance(item, str):
            if item not in names:
                raise ParameterError(f"unknown actuator {item!r}; names are {names}",
                                     name="failed", value=item)
            out.append(names.index(item))
        elif (isinstance(item, int | np.integer) and not isinstance(item, bool)
              and 0 <= int(item) < len(names)):
            out.append(int(item))
        else:
            raise ParameterError(f"failed actuators are indices 0..{len(names) - 1} or names "
                                 f"{names}, got {item!r}", name="failed", value=item)
    if len(set(out)) > 1:
        raise ParameterError("at most one actuator may fail: three are needed for 3 DOF",
                             name="failed", value=tuple(failed))
    return tuple(sorted(set(out)))


def allocate(stage: Stage, pose: Pose2D, wrench: object, *, internal_target: float = 0.0,
             params: PlantParams | None = None, backend: str = "daqp",
             failed: Iterable[int | str] = ()) -> AllocationResult:
    """One-off allocation without stroke rows (convenience; loops keep an allocator)."""
    alloc = RedundantAllocator(stage, params, backend=backend, failed=failed, smoothness=0.0)
    return alloc.allocate(pose, wrench, internal_target=internal_target)


__all__ = ["AllocationProblem", "AllocationResult", "Constraint", "Objective",
           "BACKENDS", "RedundantAllocator", "allocate", "make_backend"]
