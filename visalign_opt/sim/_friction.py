"""Carriage friction of the plant's sub-step (numba): the Karnopp–Stribeck and LuGre kicks.

Both laws share the Stribeck curve g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²), with its own
Coulomb and static levels for each direction (towards −q: the positive ones times the
negative-direction ratio), times (1 + A sin(k c + φ)) for the position ripple at the carriage
position c. The viscous term σ2 v is symmetric and position-independent.

Each kick advances one carriage's velocity over a sub-step h [s] under the net non-friction
force on it (motor − limb + end stop) [N], with the friction solved implicitly:

* Karnopp–Stribeck (:func:`stribeck_kick`): a Moreau-type velocity-level step. A carriage
  whose friction impulse can stop it within the sub-step ends at exactly zero velocity, so
  a stuck carriage does not creep; it breaks away only when its net force exceeds the static
  level.
* LuGre (:func:`lugre_kick`): bristle deflection z per carriage,
  ż = v − σ0 |v| z / g(v), F = σ0 z + σ1 ż + σ2 v. The kick is backward Euler in z and v
  together, with |v| and g(v) taken at the start of the sub-step:
  z⁺ = (z + h v⁺) / (1 + σ0 |v| h / g(v)), and m (v⁺ − v) = h (force − F(z⁺, v⁺)), which is
  linear in v⁺. The bristle spring, its damping σ1 and σ2 are all implicit, so the step is
  stable at any h (explicit Euler in z is not at stage speeds), and z stays within g/σ0.

Friction table ``fric`` (float64, shape (4, N_FRIC)), one row per carriage (U, V, W, X),
columns read through the ``FR_*`` indices and filled by :func:`friction_table`.

Every function is inlined into the sub-step (``inline="always"``; a LuGre kick left as a call
cost about 15 % of the sub-step). numba's cache does not track calls into another module:
after editing this file, clear the kernel cache (``NUMBA_CACHE_DIR``) so that
``_dynamics.py`` is recompiled.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..params import FRICTION_LAWS, PlantParams

# -- the friction table ``fric``, one row per carriage --------------------------------------
FR_COULOMB = 0  # F_c towards +q [N]
FR_STATIC = 1  # F_s towards +q [N]
FR_VISCOUS = 2  # σ2 [N s/m]
FR_STRIBECK_VELOCITY = 3  # v_s [m/s]
FR_SIGMA0 = 4  # LuGre bristle stiffness σ0 [N/m]
FR_SIGMA1 = 5  # LuGre bristle damping σ1 [N s/m]
FR_COULOMB_NEG = 6  # F_c towards −q [N]
FR_STATIC_NEG = 7  # F_s towards −q [N]
FR_RIPPLE = 8  # ripple amplitude A [-]
FR_RIPPLE_WAVENUMBER = 9  # k = 2π / λ [rad/m]
FR_RIPPLE_PHASE = 10  # φ [rad]
N_FRIC = 11

#: law codes the kernel takes, by ``PlantParams.friction_law``
LAW_STRIBECK = 0
LAW_LUGRE = 1
LAW_CODES = {"stribeck": LAW_STRIBECK, "lugre": LAW_LUGRE}
assert set(LAW_CODES) == set(FRICTION_LAWS)


def friction_table(params: PlantParams) -> np.ndarray:
    """The ``fric`` table of ``params``, shape (4, N_FRIC): each carriage's friction.

    A carriage's value is nominal × ``friction_scale`` × the parameter's own per-carriage
    factor (in that order: with unit factors the Coulomb, static and viscous entries are the
    products ``friction_scale · nominal`` exactly).
    """
    p = params
    axis = np.asarray(p.friction_scale)
    fric = np.empty((4, N_FRIC))
    fric[:, FR_COULOMB] = axis * p.friction_coulomb * np.asarray(p.coulomb_scale)
    fric[:, FR_STATIC] = axis * p.friction_static * np.asarray(p.static_scale)
    fric[:, FR_VISCOUS] = axis * p.friction_viscous * np.asarray(p.viscous_scale)
    fric[:, FR_STRIBECK_VELOCITY] = p.stribeck_velocity * np.asarray(p.stribeck_velocity_scale)
    fric[:, FR_SIGMA0] = axis * p.lugre_sigma0 * np.asarray(p.lugre_sigma0_scale)
    fric[:, FR_SIGMA1] = axis * p.lugre_sigma1 * np.asarray(p.lugre_sigma1_scale)
    fric[:, FR_COULOMB_NEG] = fric[:, FR_COULOMB] * np.asarray(p.friction_negative_ratio)
    fric[:, FR_STATIC_NEG] = fric[:, FR_STATIC] * np.asarray(p.friction_negative_ratio)
    fric[:, FR_RIPPLE] = p.friction_ripple
    fric[:, FR_RIPPLE_WAVENUMBER] = 2.0 * math.pi / p.friction_ripple_wavelength
    fric[:, FR_RIPPLE_PHASE] = p.friction_ripple_phase
    return fric


@njit(cache=True, inline="always")
def directional(fric, i, col_pos, col_neg, sign):
    """Carriage ``i``'s level in column ``col_pos`` for sign > 0, else in ``col_neg``."""
    return fric[i, col_pos] if sign > 0.0 else fric[i, col_neg]


@njit(cache=True, inline="always")
def ripple(fric, i, c):
    """Factor (1 + A sin(k c + φ)) on carriage ``i``'s levels at position c [m]; 1.0 if A = 0."""
    amp = fric[i, FR_RIPPLE]
    if amp == 0.0:
        return 1.0
    return 1.0 + amp * math.sin(fric[i, FR_RIPPLE_WAVENUMBER] * c + fric[i, FR_RIPPLE_PHASE])


@njit(cache=True, inline="always")
def stribeck_curve(fric, i, v, sign):
    """Carriage ``i``'s Stribeck curve g(v) [N] at velocity v [m/s], before the ripple.

    ``sign``: +1.0 for the levels towards +q, −1.0 for those towards −q.
    """
    r = v / fric[i, FR_STRIBECK_VELOCITY]
    f_c = directional(fric, i, FR_COULOMB, FR_COULOMB_NEG, sign)
    if r * r >= 40.0:
        return f_c  # exp(−40) < 1e-17: the Stribeck peak is gone
    return f_c + (directional(fric, i, FR_STATIC, FR_STATIC_NEG, sign) - f_c) * math.exp(-r * r)


@njit(cache=True, inline="always")
def stribeck_kick(vc, force, h, m, fric, i, c):
    """Karnopp–Stribeck: velocity [m/s] of carriage ``i`` (mass m [kg]) after the kick.

    ``vc`` is its velocity before the kick [m/s], ``c`` its position [m].
    """
    z = m * vc + h * force  # momentum without friction [N s]
    s = math.copysign(1.0, z)
    f_s = directional(fric, i, FR_STATIC, FR_STATIC_NEG, s)
    rip = ripple(fric, i, c)
    if abs(z) <= h * (rip * f_s):
        return 0.0  # friction can stop (or hold) the carriage within this sub-step
    f_cs = rip * stribeck_curve(fric, i, vc, s)
    return (z - h * s * f_cs) / (m + h * fric[i, FR_VISCOUS])


@njit(cache=True, inline="always")
def lugre_kick(vc, force, h, m, fric, i, c, bristle):
    """LuGre: velocity [m/s] of carriage ``i`` after the kick; updates ``bristle[i]`` (z [m]).

    ``vc`` is its velocity before the kick [m/s], ``c`` its position [m].
    """
    z = bristle[i]
    s0, s1, s2 = fric[i, FR_SIGMA0], fric[i, FR_SIGMA1], fric[i, FR_VISCOUS]
    speed = abs(vc)
    g = ripple(fric, i, c) * stribeck_curve(fric, i, vc, math.copysign(1.0, vc))
    if g <= 0.0:  # no Coulomb level: the bristles carry nothing
        bristle[i] = 0.0
        return (m * vc + h * force) / (m + h * s2)
    # With d = 1 + σ0 |v| h / g: z⁺ = (z + h v⁺)/d, and F = σ0 z⁺ + σ1 (z⁺ − z)/h + σ2 v⁺ is
    # linear in v⁺; m (v⁺ − v) = h (force − F) solved for v⁺, numerator and denominator
    # times g d (one division fewer on the sub-step's critical path)
    gd = g + s0 * speed * h
    v_new = ((gd * (m * vc + h * force) - h * s0 * z * (g - s1 * speed))
             / (gd * (m + h * s2) + g * h * (s0 * h + s1)))
    bristle[i] = g * (z + h * v_new) / gd
    return v_new
