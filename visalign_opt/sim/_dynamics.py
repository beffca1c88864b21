"""Compiled inner loop of the stage plant (numba): forces, friction and the sub-step integrator.

Generalised coordinates x = (x_p, y_p, phi, c_U, c_V, c_W, c_X) [m, m, rad, m ×4] and their
velocities v (7,). The limb geometry is the true stage's, written as
g_i(p) = a_i · t + cos(phi) alpha_i + sin(phi) beta_i − k_i (the joint coordinate the limb's
attachment point has), with Jacobian row J_i = [a_i, cos(phi) beta_i − sin(phi) alpha_i].

Integrator: position Verlet (drift h/2, kick h, drift h/2), second order and symplectic for the
conservative part. In the kick, dissipative forces use the start-of-step velocities and carriage
friction is solved implicitly per carriage (a Moreau-type velocity-level step): a carriage whose
friction impulse can stop it within the sub-step ends the kick at exactly zero velocity, so a
stuck carriage does not creep; it breaks away only when its net force exceeds the static level.

Geometry ``geo`` (float64, shape (4, 5)): rows (a_x, a_y, alpha, beta, k) per limb.

Parameter vector ``prm`` (float64, shape (14,)):
0 platform mass, 1 platform inertia, 2 carriage mass, 3 limb stiffness, 4 limb damping,
5 half backlash, 6 stroke, 7 stop stiffness, 8 stop damping, 9 Coulomb, 10 static,
11 Stribeck velocity, 12 viscous, 13 motor force limit. Per-axis friction ``fric`` (float64,
shape (4, 3)): rows (Coulomb, static, viscous) per carriage; entries 9, 10, 12 of ``prm`` are
the nominal values only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

N_PARAMS = 14


@njit(cache=True)
def _limb_forces(x, v, geo, prm, f, jphi, cphi, sphi):
    """Limb forces f (4,) [N] (compression > 0) and the Jacobian's phi column jphi (4,).

    ``cphi``, ``sphi`` are cos, sin of x[2].
    """
    k, d, half_b = prm[3], prm[4], prm[5]
    for i in range(4):
        ax, ay, alpha, beta = geo[i, 0], geo[i, 1], geo[i, 2], geo[i, 3]
        jp = cphi * beta - sphi * alpha
        jphi[i] = jp
        g = ax * x[0] + ay * x[1] + cphi * alpha + sphi * beta - geo[i, 4]
        gap = x[3 + i] - g
        if gap > half_b:
            e = gap - half_b
        elif gap < -half_b:
            e = gap + half_b
        else:
            f[i] = 0.0
            continue
        rel = v[3 + i] - (ax * v[0] + ay * v[1] + jp * v[2])
        f[i] = k * e + d * rel


@njit(cache=True)
def _stop_force(c, cd, prm):
    """End-stop force on a carriage at c [m] moving at cd [m/s]; it only pushes, never pulls."""
    stroke, ks, ds = prm[6], prm[7], prm[8]
    if c > stroke:
        return min(-ks * (c - stroke) - ds * cd, 0.0)
    if c < -stroke:
        return max(-ks * (c + stroke) - ds * cd, 0.0)
    return 0.0


@njit(cache=True)
def _friction_kick(vc, force, h, prm, fric, i):
    """Velocity of carriage ``i`` after a kick of length h [s] under ``force`` [N].

    The carriage's friction (row i of ``fric``) acts as well.
    """
    m, v_s = prm[2], prm[11]
    f_c, f_s, sigma = fric[i, 0], fric[i, 1], fric[i, 2]
    z = m * vc + h * force  # momentum without friction [N s]
    if abs(z) <= h * f_s:
        return 0.0  # friction can stop (or hold) the carriage within this sub-step
    s = 1.0 if z > 0.0 else -1.0
    r = vc / v_s
    f_cs = f_c + (f_s - f_c) * math.exp(-r * r) if r * r < 40.0 else f_c
    return (z - h * s * f_cs) / (m + h * sigma)


@njit(cache=True)
def advance(x, v, u, wrench, n_sub, h, geo, prm, fric, stop_hit):
    """Advance the state (x, v) in place by ``n_sub`` sub-steps of ``h`` [s].

    ``u`` (4,) are the applied motor forces [N], ``wrench`` (3,) the external platform wrench
    [N, N, N m]; ``stop_hit`` (4,) bool is set for every carriage found beyond the stroke.
    """
    f = np.empty(4)
    jphi = np.empty(4)
    xm = np.empty(7)
    inv_m, inv_i = 1.0 / prm[0], 1.0 / prm[1]
    stroke = prm[6]
    # cos/sin of phi by a Taylor expansion about the period's start: within one control
    # period |Δφ| is ≲ 1e-4 rad, so the O(Δφ⁴/24) error is far below rounding of q [m]
    phi0 = x[2]
    c0, s0 = math.cos(phi0), math.sin(phi0)
    for _ in range(n_sub):
        for j in range(7):
            xm[j] = x[j] + 0.5 * h * v[j]
        dp = xm[2] - phi0
        if abs(dp) < 1e-3:
            dp2 = dp * dp
            ca, sa = 1.0 - 0.5 * dp2, dp * (1.0 - dp2 / 6.0)
            cphi, sphi = c0 * ca - s0 * sa, s0 * ca + c0 * sa
        else:
            cphi, sphi = math.cos(xm[2]), math.sin(xm[2])
        _limb_forces(xm, v, geo, prm, f, jphi, cphi, sphi)
        fx, fy, mz = wrench[0], wrench[1], wrench[2]
        for i in range(4):
            fx += geo[i, 0] * f[i]
            fy += geo[i, 1] * f[i]
            mz += jphi[i] * f[i]
        v[0] += h * inv_m * fx
        v[1] += h * inv_m * fy
        v[2] += h * inv_i * mz
        for i in range(4):
            c = xm[3 + i]
            force = u[i] - f[i] + _stop_force(c, v[3 + i], prm)
            v[3 + i] = _friction_kick(v[3 + i], force, h, prm, fric, i)
            if c > stroke or c < -stroke:
                stop_hit[i] = True
        for j in range(7):
            x[j] = xm[j] + 0.5 * h * v[j]


@njit(cache=True)
def internal_mode(jphi, geo):
    """Unit null vector n (4,) of Jᵀ for J rows [a_i, jphi_i], signed so that n[0] > 0."""
    n = np.empty(4)
    jac = np.empty((4, 3))
    for i in range(4):
        jac[i, 0], jac[i, 1], jac[i, 2] = geo[i, 0], geo[i, 1], jphi[i]
    minor = np.empty((3, 3))
    for i in range(4):
        row = 0
        for r in range(4):
            if r != i:
                minor[row, :] = jac[r, :]
                row += 1
        a, b, c = minor[0], minor[1], minor[2]
        det = (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
               + a[2] * (b[0] * c[1] - b[1] * c[0]))
        n[i] = det if i % 2 == 0 else -det
    norm = math.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2 + n[3] ** 2)
    sign = 1.0
    for i in range(4):
        if n[i] != 0.0:
            sign = 1.0 if n[i] > 0.0 else -1.0
            break
    for i in range(4):
        n[i] *= sign / norm
    return n


@njit(cache=True)
def observe(x, v, geo, prm, resolution, out):
    """Fill ``out`` (13,) with the observation of the state (x, v).

    In order: limb forces f (4) [N], nᵀf [N], encoder readings (4) [m] and the end-stop flags
    (4) as 0/1.
    """
    f = np.empty(4)
    jphi = np.empty(4)
    _limb_forces(x, v, geo, prm, f, jphi, math.cos(x[2]), math.sin(x[2]))
    n = internal_mode(jphi, geo)
    s = 0.0
    for i in range(4):
        out[i] = f[i]
        s += n[i] * f[i]
    out[4] = s
    stroke = prm[6]
    for i in range(4):
        c = x[3 + i]
        out[5 + i] = c if resolution <= 0.0 else resolution * math.floor(c / resolution + 0.5)
        out[9 + i] = 1.0 if (c > stroke or c < -stroke) else 0.0


@njit(cache=True)
def step(x, v, u_cmd, powered, wrench, n_sub, h, geo, prm, fric, resolution, stop_hit, u,
         out):
    """One control period of the plant.

    Saturate ``u_cmd`` into ``u`` (zero where ``powered`` is 0), advance (x, v) by ``n_sub``
    sub-steps of ``h`` [s] and fill ``out`` as :func:`observe`.

    Returns False when the input or the resulting state is not finite (state then invalid).
    """
    lim = prm[13]
    for i in range(4):
        ui = u_cmd[i]
        if not math.isfinite(ui):
            return False
        u[i] = powered[i] * min(max(ui, -lim), lim)
    advance(x, v, u, wrench, n_sub, h, geo, prm, fric, stop_hit)
    for j in range(7):
        if not (math.isfinite(x[j]) and math.isfinite(v[j])):
            return False
    observe(x, v, geo, prm, resolution, out)
    return True
