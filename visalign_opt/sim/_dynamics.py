"""Compiled inner loop of the stage plant (numba): forces, friction and the sub-step integrator.

Generalised coordinates x = (x_p, y_p, phi, c_U, c_V, c_W, c_X) [m, m, rad, m ×4] and their
velocities v (7,), and the friction state: the LuGre bristle deflections z (4,) [m] (unused,
and left at 0, by the Karnopp–Stribeck law). The limb geometry is the true stage's, written as
g_i(p) = a_i · t + cos(phi) alpha_i + sin(phi) beta_i − k_i (the joint coordinate the limb's
attachment point has), with Jacobian row J_i = [a_i, cos(phi) beta_i − sin(phi) alpha_i].

Integrator: position Verlet (drift h/2, kick h, drift h/2), second order and symplectic for the
conservative part. In the kick, dissipative forces use the start-of-step velocities and carriage
friction is solved implicitly per carriage by the law's kick in :mod:`._friction` (``law``:
``LAW_STRIBECK`` or ``LAW_LUGRE``), at the carriage's mid-step position.

Geometry ``geo`` (float64, shape (4, 5)): the true stage's ``ik_coefficients``, rows
(a_x, a_y, alpha, beta, k) per limb; the Jacobian and the internal mode come from
``stage/_kernels.py``.

Parameter vector ``prm`` (float64, shape (N_PARAMS,)), read through the ``PRM_*`` indices below
and packed by :func:`pack_params`. Per-carriage friction ``fric`` (float64, shape
(4, ``_friction.N_FRIC``)): see :func:`._friction.friction_table`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..params import PlantParams
from ..stage._kernels import (
    COEF_ALPHA,
    COEF_AX,
    COEF_AY,
    COEF_BETA,
    COEF_K,
    jacobian_into,
    jacobian_phi,
    null_vector_into,
)
from ._friction import LAW_LUGRE, lugre_kick, stribeck_kick

# -- the parameter vector ``prm`` ------------------------------------------------------------
PRM_PLATFORM_MASS = 0  # [kg]
PRM_PLATFORM_INERTIA = 1  # [kg m²]
PRM_CARRIAGE_MASS = 2  # [kg]
PRM_LIMB_STIFFNESS = 3  # [N/m]
PRM_LIMB_DAMPING = 4  # [N s/m]
PRM_HALF_BACKLASH = 5  # [m]
PRM_STROKE = 6  # [m]
PRM_STOP_STIFFNESS = 7  # [N/m]
PRM_STOP_DAMPING = 8  # [N s/m]
PRM_FORCE_LIMIT = 9  # [N]
N_PARAMS = 10


def pack_params(params: PlantParams, stroke: float) -> np.ndarray:
    """The ``prm`` vector, shape (N_PARAMS,), of the plant's parameters and its stroke [m].

    The damping coefficients follow from the damping ratios with the carriage mass:
    d = 2ζ√(k m_c).
    """
    prm = np.empty(N_PARAMS)
    prm[PRM_PLATFORM_MASS] = params.platform_mass
    prm[PRM_PLATFORM_INERTIA] = params.inertia
    prm[PRM_CARRIAGE_MASS] = params.carriage_mass
    prm[PRM_LIMB_STIFFNESS] = params.limb_stiffness
    prm[PRM_LIMB_DAMPING] = 2.0 * params.limb_damping_ratio * math.sqrt(
        params.limb_stiffness * params.carriage_mass)
    prm[PRM_HALF_BACKLASH] = 0.5 * params.backlash
    prm[PRM_STROKE] = stroke
    prm[PRM_STOP_STIFFNESS] = params.hard_stop_stiffness
    prm[PRM_STOP_DAMPING] = 2.0 * params.hard_stop_damping_ratio * math.sqrt(
        params.hard_stop_stiffness * params.carriage_mass)
    prm[PRM_FORCE_LIMIT] = params.force_limit
    return prm


@njit(cache=True)
def _limb_forces(x, v, geo, prm, f, jphi, cphi, sphi):
    """Limb forces f (4,) [N] (compression > 0) and the Jacobian's phi column jphi (4,).

    ``cphi``, ``sphi`` are cos, sin of x[2].
    """
    k, d, half_b = prm[PRM_LIMB_STIFFNESS], prm[PRM_LIMB_DAMPING], prm[PRM_HALF_BACKLASH]
    for i in range(4):
        ax, ay = geo[i, COEF_AX], geo[i, COEF_AY]
        alpha, beta = geo[i, COEF_ALPHA], geo[i, COEF_BETA]
        jp = jacobian_phi(geo, i, cphi, sphi)
        jphi[i] = jp
        g = ax * x[0] + ay * x[1] + cphi * alpha + sphi * beta - geo[i, COEF_K]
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
    stroke, ks, ds = prm[PRM_STROKE], prm[PRM_STOP_STIFFNESS], prm[PRM_STOP_DAMPING]
    if c > stroke:
        return min(-ks * (c - stroke) - ds * cd, 0.0)
    if c < -stroke:
        return max(-ks * (c + stroke) - ds * cd, 0.0)
    return 0.0


@njit(cache=True)
def advance(x, v, z, u, wrench, n_sub, h, geo, prm, fric, law, stop_hit):
    """Advance the state (x, v, z) in place by ``n_sub`` sub-steps of ``h`` [s].

    ``u`` (4,) are the applied motor forces [N], ``wrench`` (3,) the external platform wrench
    [N, N, N m]; ``stop_hit`` (4,) bool is set for every carriage found beyond the stroke.
    """
    f = np.empty(4)
    jphi = np.empty(4)
    xm = np.empty(7)
    inv_m, inv_i = 1.0 / prm[PRM_PLATFORM_MASS], 1.0 / prm[PRM_PLATFORM_INERTIA]
    m_c = prm[PRM_CARRIAGE_MASS]
    lugre = law == LAW_LUGRE
    stroke = prm[PRM_STROKE]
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
            fx += geo[i, COEF_AX] * f[i]
            fy += geo[i, COEF_AY] * f[i]
            mz += jphi[i] * f[i]
        v[0] += h * inv_m * fx
        v[1] += h * inv_m * fy
        v[2] += h * inv_i * mz
        for i in range(4):
            c = xm[3 + i]
            force = u[i] - f[i] + _stop_force(c, v[3 + i], prm)
            if lugre:
                v[3 + i] = lugre_kick(v[3 + i], force, h, m_c, fric, i, c, z)
            else:
                v[3 + i] = stribeck_kick(v[3 + i], force, h, m_c, fric, i, c)
            if c > stroke or c < -stroke:
                stop_hit[i] = True
        for j in range(7):
            x[j] = xm[j] + 0.5 * h * v[j]


@njit(cache=True)
def observe(x, v, geo, prm, resolution, out):
    """Fill ``out`` (13,) with the observation of the state (x, v).

    In order: limb forces f (4) [N], nᵀf [N], encoder readings (4) [m] and the end-stop flags
    (4) as 0/1.
    """
    f = np.empty(4)
    jphi = np.empty(4)
    jac = np.empty((4, 3))
    n = np.empty(4)
    cphi, sphi = math.cos(x[2]), math.sin(x[2])
    _limb_forces(x, v, geo, prm, f, jphi, cphi, sphi)
    jacobian_into(geo, cphi, sphi, jac)
    null_vector_into(jac, n)  # the true stage's internal mode, signed as Stage.internal_mode
    s = 0.0
    for i in range(4):
        out[i] = f[i]
        s += n[i] * f[i]
    out[4] = s
    stroke = prm[PRM_STROKE]
    for i in range(4):
        c = x[3 + i]
        out[5 + i] = c if resolution <= 0.0 else resolution * math.floor(c / resolution + 0.5)
        out[9 + i] = 1.0 if (c > stroke or c < -stroke) else 0.0


@njit(cache=True)
def step(x, v, z, u_cmd, powered, wrench, n_sub, h, geo, prm, fric, law, resolution,
         stop_hit, u, out):
    """One control period of the plant.

    Saturate ``u_cmd`` into ``u`` (zero where ``powered`` is 0), advance (x, v, z) by ``n_sub``
    sub-steps of ``h`` [s] and fill ``out`` as :func:`observe`.

    Returns False when the input or the resulting state is not finite (state then invalid).
    """
    lim = prm[PRM_FORCE_LIMIT]
    for i in range(4):
        ui = u_cmd[i]
        if not math.isfinite(ui):
            return False
        u[i] = powered[i] * min(max(ui, -lim), lim)
    advance(x, v, z, u, wrench, n_sub, h, geo, prm, fric, law, stop_hit)
    for j in range(7):
        if not (math.isfinite(x[j]) and math.isfinite(v[j])):
            return False
    for i in range(4):
        if not math.isfinite(z[i]):
            return False
    observe(x, v, geo, prm, resolution, out)
    return True
