"""Compiled per-step part of the online friction identification (numba).

:func:`update` takes one control period's applied motor forces and encoder readings, forms the
carriage force balance, averages it over windows and adds every window in which a carriage
slid one way to that carriage's normal equations (:mod:`._friction_id_solve` turns them
into estimates when the estimate is read). The maths and its limits are explained in
:mod:`..friction_id`; this module fixes the memory layout, so that one call per step takes
four arguments.

Configuration ``cfg`` (float64, 1-D, built once): the scalars at the ``C_*`` indices, then the
Stribeck grid (K values) at ``C_GRID``, the window weights (N) and the matrices of
:data:`MATRICES` (the platform model, the limbs' task stiffness and damping, the linear FK, the
range-space map and n) at :func:`cfg_offsets`.

State ``st`` (float64, 1-D, :func:`state_size`): history, window accumulators, breakaway
detector and, per carriage, the augmented normal matrix Z = Σ [φ; y][φ; y]ᵀ of shape
(P + 1, P + 1) with P = K + 4 regressors:

    φ = [s, s·ē(v_s,1) … s·ē(v_s,K), v̄, −1, r̄],   y = ȳ

s the sliding direction, ē the window-averaged Stribeck shape exp(−(v/v_s)²) of candidate v_s,
v̄ the mean velocity, −1 the offset b, r̄ the nominal inertial force (its coefficient κ is the
relative inertia error).
"""

from __future__ import annotations

import math

from numba import njit

# -- cfg scalars -------------------------------------------------------------------------------
C_DT = 0  #: control period [s]
C_MC = 1  #: carriage mass [kg]
C_K = 2  #: limb stiffness [N/m]
C_D = 3  #: limb damping [N s/m]
C_WARM = 4  #: periods after an interruption in motion before windows count (the model settles)
C_RES = 6  #: encoder quantum [m]
C_MIN_COUNTS = 7  #: least |increment| per period of a sliding window [counts]
C_WINDOW = 8  #: window length N [periods]
C_STUCK = 9  #: still periods before a breakaway counts [periods]
C_RAMP = 10  #: largest change of the stuck force per period at a breakaway [N]
C_K_GRID = 11  #: number of Stribeck candidates K
C_BREAK_W = 12  #: weight of a breakaway sample relative to a window [-]
C_FORGET = 13  #: forgetting factor per window [-]
C_CONFIRM = 14  #: periods of motion that confirm a breakaway
N_SCALARS = 16
C_GRID = N_SCALARS
#: sizes of the matrices after the grid, in order: window weights (N), then
#: PHI (6 × 6) and G0, G1 (6 × 3): the platform model's exact step z⁺ = Φ z + G0 p_k + G1 p_k+1,
#: KT, DT (3 × 3): the limbs' task stiffness k JᵀJ and damping d JᵀJ,
#: PFK (3 × 4): the linear FK p = J⁺ q, JTP (4 × 3): J(JᵀJ)⁻¹, N0 (4): the null vector n
MATRICES = (("PHI", 36), ("G0", 18), ("G1", 18), ("KT", 9), ("DT", 9), ("PFK", 12),
            ("JTP", 12), ("N0", 4))


def cfg_offsets(k: int, window: int) -> dict[str, int]:
    """Offsets in ``cfg`` of the weights (``"W"``) and of each of :data:`MATRICES`."""
    out = {"W": N_SCALARS + k}
    at = N_SCALARS + k + window
    for name, size in MATRICES:
        out[name] = at
        at += size
    out["END"] = at
    return out


@njit(cache=True, inline="always")
def _cfg_at(k, window, which):  # pragma: no cover - compiled
    """:func:`cfg_offsets` inside compiled code: 0 weights, 1 PHI, … 8 N0."""
    at = N_SCALARS + k
    if which == 0:
        return at
    at += window
    sizes = (36, 18, 18, 9, 9, 12, 12, 4)
    for j in range(which - 1):
        at += sizes[j]
    return at


# -- st layout ---------------------------------------------------------------------------------
S_QM = 0  #: q_{k-1} (4)
S_Q0 = 4  #: q_k (4)
S_U0 = 8  #: u_k (4)
S_NHIST = 12  #: samples since the last interruption
S_POS = 13  #: position in the window
S_NWIN = 14  #: windows completed (all carriages)
S_WARM = 15  #: samples after the interruption before windows count (0: it began at rest)
S_Z = 16  #: platform model state (p, ṗ) (6)
S_P0 = 22  #: linear FK of q_k (3)
S_FRM = 25  #: range-space limb forces at k-1 (4) [N]
S_FR0 = 29  #: range-space limb forces at k (4) [N]
S_INCMIN = 36  #: smallest increment in the window (4) [counts]
S_INCMAX = 40  #: largest increment in the window (4) [counts]
S_STILL = 44  #: consecutive still periods (4)
S_PEND = 48  #: pending breakaway direction (4), 0 none
S_PCOUNT = 52  #: periods of motion since the pending breakaway (4)
S_PFORCE = 56  #: force of the pending breakaway (4) [N]
S_YRING = 60  #: last 4 samples of y per carriage (4 × 4)
S_NSAMP = 76  #: windows used per carriage (4)
S_NBREAK = 80  #: breakaways used per carriage (4)
S_NEFF = 84  #: effective number of samples per carriage (4), after forgetting
S_ACC = 88  #: accumulators: per carriage [ȳ, v̄, r̄, ē_1..ē_K] (4 × (3 + K))


def acc_size(k: int) -> int:
    """Accumulator entries per carriage."""
    return 3 + k


def z_offset(k: int) -> int:
    """Offset of the four augmented normal matrices in ``st``."""
    return S_ACC + 4 * acc_size(k)


def state_size(k: int) -> int:
    """Length of ``st`` for K Stribeck candidates (the last :data:`N_SCRATCH` are scratch)."""
    p1 = k + 5
    return z_offset(k) + 4 * p1 * p1 + N_SCRATCH


#: scratch entries at the end of ``st`` (per-step temporaries: nothing is allocated per step)
N_SCRATCH = 64


@njit(cache=True)
def _platform(cfg, st, q, first, scr):  # pragma: no cover - compiled
    """Advance the platform model to the reading ``q``; the range-space limb forces (4,).

    The platform on its limbs, M_p p̈ = k JᵀJ (p_FK − p) + d JᵀJ (ṗ_FK − ṗ), driven by the
    encoders' linear FK p_FK (linear between readings), stepped exactly; the limbs' range-space
    force is J(JᵀJ)⁻¹ (k JᵀJ (p_FK − p) + d JᵀJ (ṗ_FK − ṗ)). ``first``: start at rest at
    p_FK; ``scr``: scratch.
    """
    k_grid, nwin = int(cfg[C_K_GRID]), int(cfg[C_WINDOW])
    o_phi = _cfg_at(k_grid, nwin, 1)
    o_g0 = _cfg_at(k_grid, nwin, 2)
    o_g1 = _cfg_at(k_grid, nwin, 3)
    o_kt = _cfg_at(k_grid, nwin, 4)
    o_dt = _cfg_at(k_grid, nwin, 5)
    o_pfk = _cfg_at(k_grid, nwin, 6)
    o_jtp = _cfg_at(k_grid, nwin, 7)
    p1 = scr[0:3]
    for a in range(3):
        acc = 0.0
        for i in range(4):
            acc += cfg[o_pfk + 4 * a + i] * q[i]
        p1[a] = acc
    z = scr[3:9]
    if first:
        for a in range(3):
            z[a] = p1[a]
            z[3 + a] = 0.0
            st[S_P0 + a] = p1[a]
    else:
        for r in range(6):
            acc = 0.0
            for c in range(6):
                acc += cfg[o_phi + 6 * r + c] * st[S_Z + c]
            for c in range(3):
                acc += cfg[o_g0 + 3 * r + c] * st[S_P0 + c] + cfg[o_g1 + 3 * r + c] * p1[c]
            z[r] = acc
    dt = cfg[C_DT]
    wrench = scr[9:12]
    for a in range(3):
        acc = 0.0
        for c in range(3):
            acc += (cfg[o_kt + 3 * a + c] * (p1[c] - z[c])
                    + cfg[o_dt + 3 * a + c] * ((p1[c] - st[S_P0 + c]) / dt - z[3 + c]))
        wrench[a] = acc
    fr = scr[12:16]
    for i in range(4):
        acc = 0.0
        for a in range(3):
            acc += cfg[o_jtp + 3 * i + a] * wrench[a]
        fr[i] = acc
    for r in range(6):
        st[S_Z + r] = z[r]
    for a in range(3):
        st[S_P0 + a] = p1[a]
    return fr


@njit(cache=True)
def _add(st, zo, p1, phi, y, weight):  # pragma: no cover - compiled
    """Z += weight · [φ; y][φ; y]ᵀ for one carriage's matrix at offset ``zo``."""
    p = p1 - 1
    for a in range(p1):
        xa = phi[a] if a < p else y
        if xa == 0.0:
            continue
        xa *= weight
        row = zo + a * p1
        for b in range(p1):
            xb = phi[b] if b < p else y
            st[row + b] += xa * xb


@njit(cache=True)
def update(u, q, cfg, st):  # pragma: no cover - compiled
    """Take one period: ``u`` (4,) [N] applied during it, ``q`` (4,) [m] read at its end.

    Returns:
        -1 when an input is not finite (nothing changed), 1 when a carriage's normal
        equations changed, else 0.
    """
    for i in range(4):
        if not (math.isfinite(u[i]) and math.isfinite(q[i])):
            return -1
    k_grid = int(cfg[C_K_GRID])
    n_win = int(cfg[C_WINDOW])
    res = cfg[C_RES]
    dt = cfg[C_DT]
    nacc = 3 + k_grid
    p1 = k_grid + 5
    zo0 = S_ACC + 4 * nacc
    w0 = _cfg_at(k_grid, n_win, 0)
    o_n = _cfg_at(k_grid, n_win, 8)
    changed = 0
    nhist = st[S_NHIST]
    scr = st[st.size - N_SCRATCH:]
    fr = _platform(cfg, st, q, nhist == 0, scr)
    if nhist >= 2:
        pos = int(st[S_POS])
        weight = cfg[w0 + pos]
        # the force balance of the sample k (q_{k-1}, q_k, q_{k+1}; u_k, u_{k+1})
        a = scr[16:20]
        vel = scr[20:24]
        sn = 0.0
        for i in range(4):
            qm, q0 = st[S_QM + i], st[S_Q0 + i]
            a[i] = (q[i] - 2.0 * q0 + qm) / (dt * dt)
            vel[i] = (q[i] - qm) / (2.0 * dt)
            qt = (qm + 10.0 * q0 + q[i]) / 12.0
            sn += cfg[o_n + i] * (cfg[C_K] * qt + cfg[C_D] * vel[i])
        for i in range(4):
            # the carriage's mass and its limb's range-space force, triangle-averaged
            inertial = (cfg[C_MC] * a[i]
                        + (st[S_FRM + i] + 10.0 * st[S_FR0 + i] + fr[i]) / 12.0)
            y = 0.5 * (st[S_U0 + i] + u[i]) - inertial - sn * cfg[o_n + i]
            ring = S_YRING + 4 * i
            st[ring + 3] = st[ring + 2]
            st[ring + 2] = st[ring + 1]
            st[ring + 1] = st[ring]
            st[ring] = y
            ao = S_ACC + nacc * i
            st[ao] += weight * y
            st[ao + 1] += weight * vel[i]
            st[ao + 2] += weight * inertial
            for m in range(k_grid):
                r = vel[i] / cfg[C_GRID + m]
                if r * r < 50.0:
                    st[ao + 3 + m] += weight * math.exp(-r * r)
            # increments of this sample's support, in counts
            for inc in ((st[S_Q0 + i] - st[S_QM + i]) / res, (q[i] - st[S_Q0 + i]) / res):
                c = math.floor(inc + 0.5)
                if c < st[S_INCMIN + i]:
                    st[S_INCMIN + i] = c
                if c > st[S_INCMAX + i]:
                    st[S_INCMAX + i] = c
        warm = nhist >= st[S_WARM]
        # breakaway: a carriage still for a while moves on, and keeps moving the same way
        for i in range(4):
            c = math.floor((q[i] - st[S_Q0 + i]) / res + 0.5)
            direction = 0.0 if c == 0 else (1.0 if c > 0 else -1.0)
            ring = S_YRING + 4 * i
            if st[S_PEND + i] != 0.0:
                if direction == st[S_PEND + i]:
                    st[S_PCOUNT + i] += 1.0
                    if st[S_PCOUNT + i] >= cfg[C_CONFIRM]:
                        if warm and cfg[C_BREAK_W] > 0.0:
                            phi = scr[24:24 + p1 - 1]
                            phi[:] = 0.0
                            s = st[S_PEND + i]
                            phi[0] = s
                            for m in range(k_grid):
                                phi[1 + m] = s
                            phi[k_grid + 2] = -1.0
                            _add(st, zo0 + i * p1 * p1, p1, phi, st[S_PFORCE + i],
                                 cfg[C_BREAK_W])
                            st[S_NBREAK + i] += 1.0
                            st[S_NEFF + i] += cfg[C_BREAK_W]
                            changed = 1
                        st[S_PEND + i] = 0.0
                else:
                    st[S_PEND + i] = 0.0
                st[S_STILL + i] = 0.0 if direction != 0.0 else 1.0
            elif direction == 0.0:
                st[S_STILL + i] += 1.0
            else:
                # fully still samples: y_{k-1}, y_{k-2} (ring 1, 2); ring 3 checks the ramp
                y1, y2, y3 = st[ring + 1], st[ring + 2], st[ring + 3]
                if (st[S_STILL + i] >= cfg[C_STUCK] and abs(y1 - y2) <= cfg[C_RAMP]
                        and abs(y2 - y3) <= cfg[C_RAMP]):
                    st[S_PEND + i] = direction
                    st[S_PCOUNT + i] = 1.0
                    st[S_PFORCE + i] = y1
                st[S_STILL + i] = 0.0
        pos += 1
        if pos >= n_win:
            pos = 0
            st[S_NWIN] += 1.0
            lam = cfg[C_FORGET]
            phi = scr[24:24 + p1 - 1]
            mc = cfg[C_MIN_COUNTS]
            for i in range(4):
                zo = zo0 + i * p1 * p1
                if lam < 1.0:
                    st[S_NEFF + i] *= lam
                    for j in range(p1 * p1):
                        st[zo + j] *= lam
                ao = S_ACC + nacc * i
                lo, hi = st[S_INCMIN + i], st[S_INCMAX + i]
                if warm and (lo >= mc or hi <= -mc):
                    s = 1.0 if lo >= mc else -1.0
                    phi[0] = s
                    for m in range(k_grid):
                        phi[1 + m] = s * st[ao + 3 + m]
                    phi[k_grid + 1] = st[ao + 1]
                    phi[k_grid + 2] = -1.0
                    phi[k_grid + 3] = st[ao + 2]
                    _add(st, zo, p1, phi, st[ao], 1.0)
                    st[S_NSAMP + i] += 1.0
                    st[S_NEFF + i] += 1.0
                    changed = 1
                for j in range(nacc):
                    st[ao + j] = 0.0
                st[S_INCMIN + i] = 1e300
                st[S_INCMAX + i] = -1e300
        st[S_POS] = pos
    if nhist == 1:
        # a stream that begins at rest starts the platform model right; one that begins in
        # motion needs the warm-up
        st[S_WARM] = 0.0
        for i in range(4):
            if abs(q[i] - st[S_Q0 + i]) > 0.5 * res:
                st[S_WARM] = cfg[C_WARM]
    # shift the history
    for i in range(4):
        st[S_QM + i] = st[S_Q0 + i]
        st[S_Q0 + i] = q[i]
        st[S_U0 + i] = u[i]
        st[S_FRM + i] = st[S_FR0 + i] if nhist > 0 else fr[i]
        st[S_FR0 + i] = fr[i]
    st[S_NHIST] = nhist + 1.0
    return changed


@njit(cache=True)
def interrupt(st, k_grid):  # pragma: no cover - compiled
    """Forget the history and the open window (a gap in the stream); keep the statistics."""
    nacc = 3 + k_grid
    st[S_NHIST] = 0.0
    st[S_POS] = 0.0
    for i in range(4):
        st[S_INCMIN + i] = 1e300
        st[S_INCMAX + i] = -1e300
        st[S_STILL + i] = 0.0
        st[S_PEND + i] = 0.0
        for j in range(4):
            st[S_YRING + 4 * i + j] = 0.0
        for j in range(nacc):
            st[S_ACC + nacc * i + j] = 0.0


@njit(cache=True, inline="always")
def z_offset_jit(k):  # pragma: no cover - compiled
    """:func:`z_offset` inside compiled code."""
    return S_ACC + 4 * (3 + k)
