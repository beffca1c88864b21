"""Carriage friction of the plant's sub-step (numba): the Karnopp–Stribeck and LuGre kicks.

Both laws share the Stribeck curve g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²) and a level
factor on its Coulomb and static parts: (1 + A sin(k c + φ)) for the position ripple at the
carriage position c, times the negative-direction ratio when the carriage slides (or is
pushed) towards −q. The viscous term σ2 v is symmetric and position-independent.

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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..params import FRICTION_LAWS, PlantParams

# -- the friction table ``fric``, one row per carriage --------------------------------------
FR_COULOMB = 0  # F_c [N]
FR_STATIC = 1  # F_s [N]
FR_VISCOUS = 2  # σ2 [N s/m]
FR_STRIBECK_VELOCITY = 3  # v_s [m/s]
FR_SIGMA0 = 4  # LuGre bristle stiffness σ0 [N/m]
FR_SIGMA1 = 5  # LuGre bristle damping σ1 [N s/m]
FR_NEGATIVE = 6  # level ratio towards −q [-]
FR_RIPPLE = 7  # ripple amplitude A [-]
FR_RIPPLE_WAVENUMBER = 8  # k = 2π / λ [rad/m]
FR_RIPPLE_PHASE = 9  # φ [rad]
N_FRIC = 10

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
    fric[:, FR_NEGATIVE] = p.friction_negative_ratio
    fric[:, FR_RIPPLE] = p.friction_ripple
    fric[:, FR_RIPPLE_WAVENUMBER] = 2.0 * math.pi / p.friction_ripple_wavelength
    fric[:, FR_RIPPLE_PHASE] = p.friction_ripple_phase
    return fric


@njit(cache=True)
def level(fric, i, c, direction):
    """Factor on carriage ``i``'s Coulomb and static levels at position c [m].

    ``direction`` is the sign of the motion (or push): the negative-direction ratio applies
    below 0. Exactly 1.0 without ripple and asymmetry.
    """
    lv = 1.0
    amp = fric[i, FR_RIPPLE]
    if amp != 0.0:
        lv += amp * math.sin(fric[i, FR_RIPPLE_WAVENUMBER] * c + fric[i, FR_RIPPLE_PHASE])
    if direction < 0.0:
        lv *= fric[i, FR_NEGATIVE]
    return lv


@njit(cache=True)
def stribeck_curve(fric, i, v):
    """Carriage ``i``'s Stribeck curve g(v) [N] at velocity v [m/s], before the level factor."""
    r = v / fric[i, FR_STRIBECK_VELOCITY]
    f_c = fric[i, FR_COULOMB]
    return f_c + (fric[i, FR_STATIC] - f_c) * math.exp(-r * r) if r * r < 40.0 else f_c


@njit(cache=True)
def stribeck_kick(vc, force, h, m, fric, i, c):
    """Karnopp–Stribeck: velocity [m/s] of carriage ``i`` (mass m [kg]) after the kick.

    ``vc`` is its velocity before the kick [m/s], ``c`` its position [m].
    """
    z = m * vc + h * force  # momentum without friction [N s]
    s = 1.0 if z > 0.0 else -1.0
    lv = level(fric, i, c, s)
    if abs(z) <= h * (lv * fric[i, FR_STATIC]):
        return 0.0  # friction can stop (or hold) the carriage within this sub-step
    f_cs = lv * stribeck_curve(fric, i, vc)
    return (z - h * s * f_cs) / (m + h * fric[i, FR_VISCOUS])


@njit(cache=True)
def lugre_kick(vc, force, h, m, fric, i, c, bristle):
    """LuGre: velocity [m/s] of carriage ``i`` after the kick; updates ``bristle[i]`` (z [m]).

    ``vc`` is its velocity before the kick [m/s], ``c`` its position [m].
    """
    z = bristle[i]
    s0, s1, s2 = fric[i, FR_SIGMA0], fric[i, FR_SIGMA1], fric[i, FR_VISCOUS]
    rate = 0.0  # σ0 |v| / g(v) [1/s]: how fast the bristles relax towards ±g/σ0
    if vc != 0.0:
        g = level(fric, i, c, vc) * stribeck_curve(fric, i, vc)
        if g <= 0.0:  # no Coulomb level: the bristles carry nothing
            bristle[i] = 0.0
            return (m * vc + h * force) / (m + h * s2)
        rate = s0 * abs(vc) / g
    d = 1.0 + rate * h
    # z⁺ = (z + h v⁺)/d, so F = σ0 z⁺ + σ1 (z⁺ − z)/h + σ2 v⁺ = f0 + f1 v⁺
    f0 = (s0 * z - s1 * rate * z) / d
    f1 = (s0 * h + s1) / d + s2
    v_new = (m * vc + h * (force - f0)) / (m + h * f1)
    bristle[i] = (z + h * v_new) / d
    return v_new

