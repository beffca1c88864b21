"""Compiled per-step kernels of the allocator: fill and check the QP, verify the answer.

:func:`fill_kernel` overwrites the preallocated QP data in place (the maths is in
:meth:`RedundantAllocator._fill <visalign_opt.control.allocation.RedundantAllocator._fill>`);
the Jacobian, the internal mode and the task inertia come from ``stage/_kernels.py``. It also
checks the data before any solver sees it (:func:`rows_verdict`; :func:`check_problem` does
the same for a recorded problem). :func:`post_kernel` verifies the solver's u against the
bounds and rows, clips it onto the force bounds and fills the result's evidence. The command
applied when there is no verified solution is :mod:`._safe_kernel`'s (same tolerances).

Tolerances (the contract of ``AllocationResult.found``): a value x checked against a bound b
may be beyond it by at most ``VERIFY_ATOL + VERIFY_RTOL * max(|x|, |b|)``, i.e. 1 mN plus
1e-6 relative (the rows are scaled to newtons, so both tolerances are in newtons); bounds
with ``|b| >= ABSENT`` are absent. Rows whose bounds cross by less than that tolerance are
replaced by the equality at their midpoint (DAQP and OSQP refuse any crossing silently).

The scalar options reach the kernel as one float vector ``cfg``, read through the ``CFG_*``
indices below and packed by :func:`pack_config`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...stage._kernels import jacobian_into, null_vector_into, task_inertia_into
from .problem import BIG, CHANGED_G, CHANGED_H

ACTIVE_TOL = 1e-6  # a constraint within this of its bound [N] is reported active
H_TOL = 1e-12  # Hessian entries are refreshed when they moved by more than this
G_TOL = 1e-6  # unit-norm stroke-row entries are refreshed when they moved by more than this
VERIFY_ATOL = 1e-3  # absolute tolerance of the checks [N]
VERIFY_RTOL = 1e-6  # relative tolerance of the checks, to max(|value|, |bound|) [-]
ABSENT = 1e19  # a bound at or beyond this magnitude is absent [N]

# -- verdict bits of fill_kernel / check_problem (above the CHANGED_* bits) -------------------
REJECT_NONFINITE = 8  # NaN / inf in the inputs or the QP data
REJECT_CONTRADICTORY = 16  # a lower bound above its upper bound beyond tolerance
REJECT_UNREACHABLE = 32  # a row the force bounds cannot reach
REJECT_SHAPE = 64  # an input array of the wrong length (nothing was written)
REJECTED = REJECT_NONFINITE | REJECT_CONTRADICTORY | REJECT_UNREACHABLE | REJECT_SHAPE

# -- the ``violated`` code of post_kernel: -1, a constraint index 0..7, or one of these ------
VERIFIED = -1
VIOLATION_NONFINITE = 8  # u has a NaN or inf
VIOLATION_SHAPE = 9  # u is not of shape (4,)

# -- the option vector ``cfg`` ---------------------------------------------------------------
CFG_RHO = 0  # internal-force weight ρ [-]
CFG_EPS = 1  # smoothness weight ε [-]
CFG_PLATFORM_MASS = 2  # m_p [kg]
CFG_PLATFORM_INERTIA = 3  # I_z [kg·m²]
CFG_ROOM = 4  # stroke − margin: where the stroke rows stop a joint [m]
CFG_BRAKE = 5  # deceleration of the braking-distance bound [m/s²]
CFG_RATE = 6  # control-barrier rate over the period, γ/dt [1/s]
CFG_DT = 7  # control period [s]
CFG_VLIM = 8  # joint-speed limit [m/s] (inf: none)
N_CFG = 9

#: shape of the ``scratch`` work array of :func:`fill_kernel`
SCRATCH_SHAPE = (7, 4)


def pack_config(*, internal_weight: float, smoothness: float, platform_mass: float,
                platform_inertia: float, room: float, brake_accel: float, rate: float,
                dt: float, velocity_limit: float) -> np.ndarray:
    """The ``cfg`` vector, shape (N_CFG,), of :func:`fill_kernel` (units as the CFG_* names)."""
    cfg = np.empty(N_CFG)
    cfg[CFG_RHO] = internal_weight
    cfg[CFG_EPS] = smoothness
    cfg[CFG_PLATFORM_MASS] = platform_mass
    cfg[CFG_PLATFORM_INERTIA] = platform_inertia
    cfg[CFG_ROOM] = room
    cfg[CFG_BRAKE] = brake_accel
    cfg[CFG_RATE] = rate
    cfg[CFG_DT] = dt
    cfg[CFG_VLIM] = velocity_limit
    return cfg


@njit(cache=True)
def _tol(value, bound):  # pragma: no cover - compiled
    """The check tolerance for ``value`` against ``bound`` [N] (see the module docstring)."""
    return VERIFY_ATOL + VERIFY_RTOL * max(abs(value), abs(bound))


@njit(cache=True)
def _finite(x):  # pragma: no cover - compiled
    """True when x is neither NaN nor ±inf."""
    return abs(x) < np.inf


@njit(cache=True)
def rows_verdict(G, bl, bu):  # pragma: no cover - compiled
    """Check the bounds bl ≤ (u, G u) ≤ bu before a solve; tidy them in place.

    ±inf bounds become ±BIG (finite ones are kept: the checks and the backends treat
    |b| ≥ ABSENT as absent); bounds crossing by less than the tolerance become the equality
    at their midpoint. G must be finite (the callers check it).

    Args:
        G: rows, shape (4, 4).
        bl: lower bounds of (u, G u) [N], shape (8,).
        bu: upper bounds of (u, G u) [N], shape (8,).

    Returns:
        0 or the bits REJECT_NONFINITE (a NaN bound), REJECT_CONTRADICTORY (lower above upper
        beyond tolerance), REJECT_UNREACHABLE (a row beyond the reach of the force box).
    """
    verdict = 0
    for k in range(8):
        lo, hi = bl[k], bu[k]
        if lo != lo or hi != hi:
            verdict |= REJECT_NONFINITE
            continue
        if abs(lo) == np.inf:
            lo = BIG if lo > 0.0 else -BIG
        if abs(hi) == np.inf:
            hi = BIG if hi > 0.0 else -BIG
        if lo > hi:
            if lo - hi > _tol(lo, hi):
                verdict |= REJECT_CONTRADICTORY
            else:
                lo = hi = 0.5 * (lo + hi)
        bl[k], bu[k] = lo, hi
    if verdict:
        return verdict
    for i in range(4):
        reach_lo = reach_hi = 0.0
        for j in range(4):
            a, b = G[i, j] * bl[j], G[i, j] * bu[j]
            reach_lo += min(a, b)
            reach_hi += max(a, b)
        lo, hi = bl[4 + i], bu[4 + i]
        if reach_lo - hi > _tol(reach_lo, hi) or lo - reach_hi > _tol(lo, reach_hi):
            verdict |= REJECT_UNREACHABLE
    return verdict


@njit(cache=True)
def check_problem(H, c, G, bl, bu, jac, n, wrench, target):  # pragma: no cover - compiled
    """:func:`rows_verdict` plus finiteness of all other data, for a recorded problem.

    Args:
        H: Hessian, shape (4, 4).
        c: linear term, shape (4,).
        G: rows, shape (4, 4).
        bl: lower bounds of (u, G u) [N], shape (8,); tidied in place.
        bu: upper bounds of (u, G u) [N], shape (8,); tidied in place.
        jac: J, shape (4, 3).
        n: the internal mode, shape (4,).
        wrench: w* [N, N, N·m], shape (3,).
        target: f* [N].

    Returns:
        0 or REJECT_* bits.
    """
    ok = _finite(target)
    for i in range(4):
        ok = ok and _finite(c[i]) and _finite(n[i])
        for j in range(4):
            ok = ok and _finite(H[i, j]) and _finite(G[i, j])
        for k in range(3):
            ok = ok and _finite(jac[i, k])
    for k in range(3):
        ok = ok and _finite(wrench[k])
    if not ok:
        return REJECT_NONFINITE
    return rows_verdict(G, bl, bu)


_FILL_SIGNATURE = ("int64(float64, float64[::1], float64, float64[::1], float64[::1], "
                   "boolean, float64[:, ::1], float64[::1], float64[::1], float64[::1], "
                   "float64[::1], "
                   "float64[:, ::1], float64[::1], float64[:, ::1], float64[::1], "
                   "float64[:, ::1], float64[::1], float64[::1], float64[:, ::1], "
                   "float64[::1])")


@njit(_FILL_SIGNATURE, cache=True)
def fill_kernel(phi, wrench, target, q, qd, rows_on, coef, w, mass_c, cfg, u_prev,
                jac, n, H, lin, G, bl, bu, scratch, wrench_out):  # pragma: no cover - compiled
    """Write one step's QP data in place and check it.

    Compiled for these types only (contiguous float64 arrays): a call with other types
    (complex, integer, read-only or strided arrays) raises ``TypeError`` before anything is
    written.

    Args:
        phi: estimated platform rotation [rad].
        wrench: desired platform wrench w* [N, N, N·m], shape (3,).
        target: commanded internal force f* [N].
        q: joint positions [m], shape (4,) (read only when ``rows_on``).
        qd: joint velocities [m/s], shape (4,) (read only when ``rows_on``).
        rows_on: build the stroke rows (else they are zero with absent bounds).
        coef: the nominal stage's IK coefficients, shape (4, 5).
        w: output, the wrench weights W = 1/‖J[:, k]‖², shape (3,).
        mass_c: carriage masses [kg], shape (4,).
        cfg: options, shape (N_CFG,) (see :func:`pack_config`).
        u_prev: the smoothness anchor [N], shape (4,).
        jac: output J, shape (4, 3).
        n: output, the unit internal mode, shape (4,).
        H: Hessian, shape (4, 4): entries are written only where they moved by > H_TOL.
        lin: output, the linear term c, shape (4,).
        G: stroke rows, shape (4, 4): entries are written only where they moved by > G_TOL.
        bl: lower bounds of (u, G u), shape (8,): the row part is written.
        bu: upper bounds of (u, G u), shape (8,): the row part is written.
        scratch: work array, shape SCRATCH_SHAPE.
        wrench_out: output, a copy of ``wrench``, shape (3,).

    Returns:
        Bits CHANGED_H, CHANGED_G: which of H and G were rewritten; plus REJECT_SHAPE (an
        input of the wrong length: nothing written), REJECT_NONFINITE (a NaN or inf input or
        QP entry; NaN entries of H and G are not stored), REJECT_CONTRADICTORY or
        REJECT_UNREACHABLE (see :func:`rows_verdict`).
    """
    if wrench.shape[0] != 3 or q.shape[0] != 4 or qd.shape[0] != 4 or u_prev.shape[0] != 4:
        return REJECT_SHAPE
    # every checked value x adds x·0 to ``probe``: 0 when all are finite, else NaN (branch-free)
    probe = phi * 0.0 + target * 0.0
    for k in range(3):
        wrench_out[k] = wrench[k]
        probe += wrench[k] * 0.0
    if rows_on:
        for i in range(4):
            probe += q[i] * 0.0 + qd[i] * 0.0
    c, s = np.cos(phi), np.sin(phi)
    jacobian_into(coef, c, s, jac)
    null_vector_into(jac, n)
    for k in range(3):  # W: 1/‖J[:, k]‖² at this pose (k < 2: the constant axis columns)
        col = 0.0
        for i in range(4):
            col += jac[i, k] * jac[i, k]
        w[k] = 1.0 / col
    rho, eps = cfg[CFG_RHO], cfg[CFG_EPS]
    changed = 0
    for i in range(4):
        jw_w = 0.0
        for k in range(3):
            jw_w += jac[i, k] * w[k] * wrench[k]
        lin[i] = -2.0 * (jw_w + rho * target * n[i] + eps * u_prev[i])
        probe += lin[i] * 0.0
        for j in range(4):
            acc = 0.0
            for k in range(3):
                acc += jac[i, k] * w[k] * jac[j, k]
            value = 2.0 * (acc + rho * n[i] * n[j] + (eps if i == j else 0.0))
            probe += value * 0.0
            if abs(value - H[i, j]) > H_TOL:
                changed |= CHANGED_H
                H[i, j] = value
    if not rows_on:
        for i in range(4):
            for j in range(4):
                if G[i, j] != 0.0:
                    changed |= CHANGED_G
                    G[i, j] = 0.0
            bl[4 + i] = -BIG
            bu[4 + i] = BIG
        if probe != 0.0:  # NaN
            return changed | REJECT_NONFINITE
        return changed | rows_verdict(G, bl, bu)
    # task inertia M = diag(m_p, m_p, I_p) + Jᵀ diag(m_c) J, A = J M⁻¹ Jᵀ
    mass = scratch[4:, :3]
    task_inertia_into(jac, cfg[CFG_PLATFORM_MASS], cfg[CFG_PLATFORM_INERTIA], mass_c, mass)
    m00, m11, m22 = mass[0, 0], mass[1, 1], mass[2, 2]
    m01, m02, m12 = mass[0, 1], mass[0, 2], mass[1, 2]
    c00, c01, c02 = m11 * m22 - m12 * m12, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11
    c11, c12, c22 = m00 * m22 - m02 * m02, m01 * m02 - m00 * m12, m00 * m11 - m01 * m01
    det = m00 * c00 + m01 * c01 + m02 * c02
    minv_jt = scratch  # rows 0-2: M⁻¹ Jᵀ (3, 4) by the adjugate of the symmetric M; row 3: A
    for j in range(4):
        x, y, z = jac[j, 0], jac[j, 1], jac[j, 2]
        minv_jt[0, j] = (c00 * x + c01 * y + c02 * z) / det
        minv_jt[1, j] = (c01 * x + c11 * y + c12 * z) / det
        minv_jt[2, j] = (c02 * x + c12 * y + c22 * z) / det
    room, brake, rate = cfg[CFG_ROOM], cfg[CFG_BRAKE], cfg[CFG_RATE]
    dt, vlim = cfg[CFG_DT], cfg[CFG_VLIM]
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
            probe += value * 0.0
            if abs(value - G[i, j]) > G_TOL:
                changed |= CHANGED_G
                G[i, j] = value
        up, down = room - q[i], room + q[i]
        v_hi = min(np.sqrt(2.0 * brake * max(up, 0.0)), rate * up, vlim)
        v_lo = -min(np.sqrt(2.0 * brake * max(down, 0.0)), rate * down, vlim)
        bu[4 + i] = (v_hi - qd[i]) / (dt * norm)
        bl[4 + i] = (v_lo - qd[i]) / (dt * norm)
    if probe != 0.0:  # NaN
        return changed | REJECT_NONFINITE
    return changed | rows_verdict(G, bl, bu)


_POST_SIGNATURE = ("Tuple((float64, boolean, int64))(float64[:], float64[:, ::1], float64[::1], "
                   "float64[::1], float64[:, ::1], float64[::1], float64[::1], float64[::1], "
                   "boolean[::1])")


@njit(_POST_SIGNATURE, cache=True)
def post_kernel(u, jac, n, wrench, G, bl, bu, residual, active):  # pragma: no cover
    """Verify u against its bounds and rows, clip it onto the force bounds, fill the evidence.

    The check (tolerances in the module docstring): u finite, of shape (4,), within the force
    bounds; then, for the clipped u that is applied, every row within its bounds.

    Args:
        u: the solver's answer [N], shape (4,); clipped in place unless it failed the force
            check.
        jac: J, shape (4, 3).
        n: the unit internal mode, shape (4,).
        wrench: desired wrench w* [N, N, N·m], shape (3,).
        G: stroke rows, shape (4, 4).
        bl: lower bounds of (u, G u), shape (8,).
        bu: upper bounds of (u, G u), shape (8,).
        residual: output Jᵀu − w*, shape (3,).
        active: output, which of the 8 constraints are within ACTIVE_TOL of a bound.

    Returns:
        (nᵀu [N], any constraint active, violated): ``violated`` is VERIFIED (-1), the index
        of the first violated constraint (0..3 force bounds, 4..7 rows), VIOLATION_NONFINITE
        or VIOLATION_SHAPE; nᵀu is NaN when u failed the force check.
    """
    if u.shape[0] != 4:
        return np.nan, False, VIOLATION_SHAPE
    for i in range(4):
        if not _finite(u[i]):
            return np.nan, False, VIOLATION_NONFINITE
    for i in range(4):
        if bl[i] - u[i] > _tol(u[i], bl[i]) or u[i] - bu[i] > _tol(u[i], bu[i]):
            return np.nan, False, i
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
    violated = VERIFIED
    for i in range(4):
        active[i] = (u[i] - bl[i] < ACTIVE_TOL) or (bu[i] - u[i] < ACTIVE_TOL)
        row = 0.0
        for j in range(4):
            row += G[i, j] * u[j]
        lo, hi = bl[4 + i], bu[4 + i]
        active[4 + i] = (row - lo < ACTIVE_TOL) or (hi - row < ACTIVE_TOL)
        if violated == VERIFIED and ((lo > -ABSENT and lo - row > _tol(row, lo))
                                     or (hi < ABSENT and row - hi > _tol(row, hi))
                                     or not _finite(row)):
            violated = 4 + i
    limited = False
    for i in range(8):  # a fixed bound (failed actuator, lb = ub) does not count
        limited = limited or (active[i] and bl[i] != bu[i])
    return internal, limited, violated


__all__ = ["ABSENT", "ACTIVE_TOL", "CFG_BRAKE", "CFG_DT", "CFG_EPS", "CFG_PLATFORM_INERTIA",
           "CFG_PLATFORM_MASS", "CFG_RATE", "CFG_RHO", "CFG_ROOM", "CFG_VLIM", "G_TOL", "H_TOL",
           "N_CFG", "REJECTED", "REJECT_CONTRADICTORY", "REJECT_NONFINITE", "REJECT_SHAPE",
           "REJECT_UNREACHABLE", "SCRATCH_SHAPE", "VERIFIED", "VERIFY_ATOL",
           "VERIFY_RTOL", "VIOLATION_NONFINITE", "VIOLATION_SHAPE", "check_problem",
           "fill_kernel", "pack_config", "post_kernel", "rows_verdict"]
