"""The runtime servo law: observer, delay prediction, PID with integrator management, filter.

One kernel serves any number of independent axes — the three task axes (x, y, φ) of the
redundant controller, or N joint axes of a joint-PID baseline. Per axis and per control step
k, from the measured coordinate y_k (FK of the encoders for a task axis, the encoder for a
joint axis) and the reference (r, ṙ, r̈) **for the instant the new command takes effect**,
t_k + delay·dt::

    ν      = y_k − p̂                           innovation (p̂, v̂: prior estimates for t_k)
    p, v   = p̂ + l₁ ν,  v̂ + l₂ ν                current estimate (Luenberger, rigid model)
    if delay: p ← p + dt v + dt²/2 a_{k−1},  v ← v + dt a_{k−1}   (state at t_{k+1}, when the
              new command starts: the command a_{k−1} computed last step acts until then)
    e_I    = r − delay·dt·ṙ − y_k                measured error at t_k
    I      ← clip(I + dt·e_I, ±I_max)           only when integrating and |e_I| > dead band
    f      = k_p (r − p) + k_d (ṙ − v) + k_i I   feedback acceleration
    a_k    = r̈ + F(z) f                          F: biquad filter (unit DC gain) at the limb mode
    p̂, v̂  ← p + dt v + dt²/2 a_app,  v + dt a_app   a_app = a_{k−1} (delay 1) or a_k (delay 0)

The observer's model is the rigid double integrator driven by the law's own commands (it
knows which command is acting during each period); the limb compliance is left to the
filter and to the design's margins. The integrator integrates the *measured* error (not the
estimate), so that friction or a model error leaves no steady-state offset, and it is an
explicit state: a stiction treatment may freeze it (``integrate=False``), give it a dead
band (``COEF_I_DEADBAND``) or set it (``state[:, ST_INT]``). Anti-windup: the clamp
``COEF_I_LIMIT`` and freezing while the allocation saturates. If the drive could not realise
a command (saturation, allocation limits), report the acceleration it will actually apply
with :func:`servo_applied` before the next step, so the observer stays honest.

The caller multiplies a by the nominal mass (task: w = M_nom a plus friction feed-forward,
then the allocation QP; joint: u = m_j a). The coefficients come from
:func:`~visalign_opt.control.servo.design.design_servo`.

State layout, ``state`` float64 (n_axes, N_STATE):
``ST_POS`` p̂ [m | rad], ``ST_VEL`` v̂ [m/s | rad/s], ``ST_INT`` ∫e dt [m·s | rad·s],
``ST_CMD`` last command a_{k−1} [m/s² | rad/s²], ``ST_F1``, ``ST_F2`` filter states
[m/s² | rad/s²].

Coefficient layout, ``coef`` float64 (n_axes, N_COEF): see the ``COEF_*`` constants.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..._validate import as_array

# -- state layout (per axis) ------------------------------------------------------------------
ST_POS = 0  #: prior position estimate p̂ for the current step [m] or [rad]
ST_VEL = 1  #: prior velocity estimate v̂ [m/s] or [rad/s]
ST_INT = 2  #: integral of the measured error ∫(r − y) dt [m·s] or [rad·s]
ST_CMD = 3  #: last command a_{k−1} (acting now when delay = 1) [m/s²] or [rad/s²]
ST_F1 = 4  #: filter state 1 (transposed direct form II) [m/s²] or [rad/s²]
ST_F2 = 5  #: filter state 2
N_STATE = 6

# -- coefficient layout (per axis) ------------------------------------------------------------
COEF_KP = 0  #: position gain k_p [1/s²]
COEF_KD = 1  #: velocity gain k_d [1/s]
COEF_KI = 2  #: integral gain k_i [1/s³]
COEF_L_POS = 3  #: observer gain on the position estimate l₁ [-]
COEF_L_VEL = 4  #: observer gain on the velocity estimate l₂ [1/s]
COEF_DT = 5  #: control period dt [s]
COEF_DELAY = 6  #: computation delay [periods], 0.0 or 1.0
COEF_B0 = 7  #: filter numerator b₀ [-]
COEF_B1 = 8  #: filter numerator b₁ [-]
COEF_B2 = 9  #: filter numerator b₂ [-]
COEF_A1 = 10  #: filter denominator a₁ [-] (a₀ = 1)
COEF_A2 = 11  #: filter denominator a₂ [-]
COEF_I_LIMIT = 12  #: clamp on ``|∫e dt|`` [m·s] or [rad·s] (anti-windup)
COEF_I_DEADBAND = 13  #: ``|e|`` at or below which the integrator holds [m] or [rad] (0: none)
N_COEF = 14


def servo_step_py(coef: np.ndarray, state: np.ndarray, y: np.ndarray, r: np.ndarray,
                  rd: np.ndarray, rdd: np.ndarray, integrate: bool, out: np.ndarray) -> None:
    """Plain-Python reference of :func:`servo_step` (same arguments, same results).

    Args:
        coef: design coefficients, shape (n, N_COEF).
        state: law state, shape (n, N_STATE); updated in place.
        y: measured coordinates at t_k, shape (n,) [m] or [rad].
        r: reference position for t_k + delay·dt, shape (n,).
        rd: reference velocity, same instant, shape (n,) [m/s] or [rad/s].
        rdd: reference acceleration (feed-forward), shape (n,) [m/s²] or [rad/s²].
        integrate: let the integrators run (False freezes them).
        out: receives the acceleration commands a_k, shape (n,) [m/s²] or [rad/s²].
    """
    for i in range(coef.shape[0]):
        c, s = coef[i], state[i]
        dt, delay = c[COEF_DT], c[COEF_DELAY]
        innov = y[i] - s[ST_POS]
        p = s[ST_POS] + c[COEF_L_POS] * innov
        v = s[ST_VEL] + c[COEF_L_VEL] * innov
        a_prev = s[ST_CMD]
        if delay > 0.5:
            p_ctl = p + dt * v + 0.5 * dt * dt * a_prev
            v_ctl = v + dt * a_prev
        else:
            p_ctl, v_ctl = p, v
        e_meas = r[i] - delay * dt * rd[i] - y[i]
        if integrate and abs(e_meas) > c[COEF_I_DEADBAND]:
            lim = c[COEF_I_LIMIT]
            s[ST_INT] = min(max(s[ST_INT] + dt * e_meas, -lim), lim)
        fb = (c[COEF_KP] * (r[i] - p_ctl) + c[COEF_KD] * (rd[i] - v_ctl)
              + c[COEF_KI] * s[ST_INT])
        filt = c[COEF_B0] * fb + s[ST_F1]
        s[ST_F1] = c[COEF_B1] * fb - c[COEF_A1] * filt + s[ST_F2]
        s[ST_F2] = c[COEF_B2] * fb - c[COEF_A2] * filt
        a = rdd[i] + filt
        applied = a_prev if delay > 0.5 else a
        s[ST_POS] = p + dt * v + 0.5 * dt * dt * applied
        s[ST_VEL] = v + dt * applied
        s[ST_CMD] = a
        out[i] = a


@njit(cache=True)
def servo_step(coef, state, y, r, rd, rdd, integrate, out):  # pragma: no cover - compiled
    """One control step of the servo law on n independent axes (numba).

    Args:
        coef: design coefficients, float64 (n, N_COEF), C-contiguous.
        state: law state, float64 (n, N_STATE); updated in place.
        y: measured coordinates at t_k, float64 (n,) [m] or [rad].
        r: reference position for t_k + delay·dt, float64 (n,).
        rd: reference velocity, same instant, float64 (n,) [m/s] or [rad/s].
        rdd: reference acceleration (feed-forward), float64 (n,) [m/s²] or [rad/s²].
        integrate: bool, let the integrators run (False freezes them).
        out: float64 (n,), receives the acceleration commands a_k [m/s²] or [rad/s²].
    """
    for i in range(coef.shape[0]):
        dt = coef[i, COEF_DT]
        delay = coef[i, COEF_DELAY]
        innov = y[i] - state[i, ST_POS]
        p = state[i, ST_POS] + coef[i, COEF_L_POS] * innov
        v = state[i, ST_VEL] + coef[i, COEF_L_VEL] * innov
        a_prev = state[i, ST_CMD]
        if delay > 0.5:
            p_ctl = p + dt * v + 0.5 * dt * dt * a_prev
            v_ctl = v + dt * a_prev
        else:
            p_ctl = p
            v_ctl = v
        e_meas = r[i] - delay * dt * rd[i] - y[i]
        if integrate and abs(e_meas) > coef[i, COEF_I_DEADBAND]:
            lim = coef[i, COEF_I_LIMIT]
            state[i, ST_INT] = min(max(state[i, ST_INT] + dt * e_meas, -lim), lim)
        fb = (coef[i, COEF_KP] * (r[i] - p_ctl) + coef[i, COEF_KD] * (rd[i] - v_ctl)
              + coef[i, COEF_KI] * state[i, ST_INT])
        filt = coef[i, COEF_B0] * fb + state[i, ST_F1]
        state[i, ST_F1] = coef[i, COEF_B1] * fb - coef[i, COEF_A1] * filt + state[i, ST_F2]
        state[i, ST_F2] = coef[i, COEF_B2] * fb - coef[i, COEF_A2] * filt
        a = rdd[i] + filt
        applied = a_prev if delay > 0.5 else a
        state[i, ST_POS] = p + dt * v + 0.5 * dt * dt * applied
        state[i, ST_VEL] = v + dt * applied
        state[i, ST_CMD] = a
        out[i] = a


def servo_applied_py(coef: np.ndarray, state: np.ndarray, applied: np.ndarray) -> None:
    """Plain-Python reference of :func:`servo_applied` (same arguments, same results)."""
    for i in range(coef.shape[0]):
        dt = coef[i, COEF_DT]
        delta = applied[i] - state[i, ST_CMD]
        if coef[i, COEF_DELAY] < 0.5:  # the prediction already used the command
            state[i, ST_POS] += 0.5 * dt * dt * delta
            state[i, ST_VEL] += dt * delta
        state[i, ST_CMD] = applied[i]


@njit(cache=True)
def servo_applied(coef, state, applied):  # pragma: no cover - compiled
    """Tell the law which acceleration the drive will really apply for its last command.

    Call after :func:`servo_step` when the command could not be realised (saturation):
    with delay 1 it replaces the command the observer will propagate next step; with
    delay 0 it also corrects the prediction already made with it.

    Args:
        coef: design coefficients, float64 (n, N_COEF).
        state: law state, float64 (n, N_STATE); updated in place.
        applied: the realised accelerations (e.g. M_nom⁻¹ Jᵀ u), float64 (n,)
            [m/s²] or [rad/s²].
    """
    for i in range(coef.shape[0]):
        dt = coef[i, COEF_DT]
        delta = applied[i] - state[i, ST_CMD]
        if coef[i, COEF_DELAY] < 0.5:
            state[i, ST_POS] += 0.5 * dt * dt * delta
            state[i, ST_VEL] += dt * delta
        state[i, ST_CMD] = applied[i]


def initial_state(y: np.ndarray, *, velocity: np.ndarray | None = None,
                  previous: np.ndarray | None = None) -> np.ndarray:
    """A law state that starts at rest at the measured ``y`` (bumpless), shape (n, N_STATE).

    Args:
        y: measured coordinates, shape (n,).
        velocity: initial velocity estimates, shape (n,); default 0.
        previous: a running state to carry the integrators, filter states and last
            command over from (so a new move does not zero them into a bump); default none.
    """
    y = as_array(y, "y", (None,))
    state = np.zeros((y.size, N_STATE))
    if previous is not None:
        state[:] = as_array(previous, "previous", (y.size, N_STATE))
    state[:, ST_POS] = y
    state[:, ST_VEL] = 0.0 if velocity is None else as_array(velocity, "velocity", (y.size,))
    return state


__all__ = ["COEF_A1", "COEF_A2", "COEF_B0", "COEF_B1", "COEF_B2", "COEF_DELAY", "COEF_DT",
           "COEF_I_DEADBAND", "COEF_I_LIMIT", "COEF_KD", "COEF_KI", "COEF_KP", "COEF_L_POS",
           "COEF_L_VEL", "N_COEF", "N_STATE", "ST_CMD", "ST_F1", "ST_F2", "ST_INT", "ST_POS",
           "ST_VEL", "initial_state", "servo_applied", "servo_applied_py", "servo_step",
           "servo_step_py"]
