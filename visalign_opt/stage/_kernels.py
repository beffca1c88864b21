"""Compiled stage maths (numba): the one source of the kinematics inside per-step kernels.

The simulator's sub-step (``sim/_dynamics.py``) and the allocation QP's fill kernel
(``control/allocation/_kernels.py``) call these instead of writing the formulas out again;
``tests/test_kernels.py`` checks each against :class:`~visalign_opt.stage.Stage`.

Geometry ``coef`` (float64, shape (L, 5)) is :attr:`Stage.ik_coefficients
<visalign_opt.stage.Stage.ik_coefficients>`: rows (a_x, a_y, α, β, k) per limb, with
q = A t + cos φ α + sin φ β − k, so the Jacobian row i is [a_xᵢ, a_yᵢ, cos φ βᵢ − sin φ αᵢ].

Everything writes into caller-provided arrays (``*_into``) so that nothing allocates per step,
and every function is inlined into its callers (``inline="always"``): the plant's sub-step and
the allocator's fill kernel run as fast as with the formulas written out (measured). numba's
cache does not track calls into another module: after editing this file, clear the kernel
cache (``NUMBA_CACHE_DIR``) so that the callers are recompiled.
"""

from __future__ import annotations

import math

from numba import njit

#: column indices of ``coef`` (:attr:`Stage.ik_coefficients`)
COEF_AX, COEF_AY, COEF_ALPHA, COEF_BETA, COEF_K = 0, 1, 2, 3, 4

#: return values of :func:`paper_forward_into`
FK_OK = 0
FK_OUT_OF_RANGE = 1

_SQRT2 = math.sqrt(2.0)
_QUARTER_PI = math.pi / 4.0


@njit(cache=True, inline="always")
def jacobian_phi(coef, i, c, s):  # pragma: no cover - compiled
    """Entry i of the Jacobian's φ column, dqᵢ/dφ = c βᵢ − s αᵢ [m] (c, s = cos φ, sin φ).

    The x and y columns are constant (a_xᵢ, a_yᵢ); kernels that keep them apart call this
    per limb, the others :func:`jacobian_into`.
    """
    return c * coef[i, COEF_BETA] - s * coef[i, COEF_ALPHA]


@njit(cache=True, inline="always")
def jacobian_into(coef, c, s, jac):  # pragma: no cover - compiled
    """Write the Jacobian J = dq/dp at rotation φ into ``jac``.

    Args:
        coef: IK coefficients, shape (L, 5) (see the module docstring).
        c: cos φ [-].
        s: sin φ [-].
        jac: output, shape (L, 3): rows [a_xᵢ, a_yᵢ, c βᵢ − s αᵢ] ([-, -, m]).
    """
    for i in range(coef.shape[0]):
        jac[i, 0] = coef[i, COEF_AX]
        jac[i, 1] = coef[i, COEF_AY]
        jac[i, 2] = jacobian_phi(coef, i, c, s)


@njit(cache=True, inline="always")
def null_vector_into(jac, out):  # pragma: no cover - compiled
    """Write the unit null vector n of Jᵀ (the internal-force mode) into ``out``.

    n is built from the signed 3×3 minors of J (nᵢ = (−1)ⁱ det J without row i), normalised,
    and signed like :meth:`Stage.internal_mode <visalign_opt.stage.Stage.internal_mode>`: its
    first entry larger than 1e-12 in magnitude is positive.

    Args:
        jac: the Jacobian, shape (4, 3).
        out: output n, shape (4,), unit norm; zeros when J has rank < 3.

    Returns:
        The norm of the signed-minor vector before normalisation [m] (0: J is singular).
    """
    for i in range(4):
        r0 = 1 if i == 0 else 0
        r1 = 2 if i <= 1 else 1
        r2 = 3 if i <= 2 else 2
        a0, a1, a2 = jac[r0, 0], jac[r0, 1], jac[r0, 2]
        b0, b1, b2 = jac[r1, 0], jac[r1, 1], jac[r1, 2]
        c0, c1, c2 = jac[r2, 0], jac[r2, 1], jac[r2, 2]
        det = (a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0)
               + a2 * (b0 * c1 - b1 * c0))
        out[i] = det if i % 2 == 0 else -det
    norm = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3])
    if norm == 0.0:
        return 0.0
    sign = 1.0
    for i in range(4):
        if abs(out[i]) > 1e-12 * norm:
            sign = 1.0 if out[i] > 0.0 else -1.0
            break
    scale = sign / norm
    for i in range(4):
        out[i] *= scale
    return norm


@njit(cache=True, inline="always")
def paper_forward_into(q, h, out):  # pragma: no cover - compiled
    """Closed-form least-squares FK of the paper's square stage (as :meth:`Stage.forward`).

    Δx = (U − W)/2, Δy = (V − X)/2, c = mean(q), φ = asin((1 + 2c/h)/√2) − π/4.

    Args:
        q: joint readings (U, V, W, X) [m], shape (4,).
        h: side of the base and platform squares [m].
        out: output pose (x [m], y [m], φ [rad]), shape (3,); φ is NaN when out of range.

    Returns:
        :data:`FK_OK`, or :data:`FK_OUT_OF_RANGE` when the readings imply no real rotation
        (|(1 + 2c/h)/√2| > 1, or non-finite readings). Nothing is clamped.
    """
    u, v, w, x = q[0], q[1], q[2], q[3]
    out[0] = 0.5 * (u - w)
    out[1] = 0.5 * (v - x)
    c = 0.25 * (u + v + w + x)
    arg = (1.0 + 2.0 * c / h) / _SQRT2
    if not (-1.0 <= arg <= 1.0):  # also catches NaN
        out[2] = math.nan
        return FK_OUT_OF_RANGE
    out[2] = math.asin(arg) - _QUARTER_PI
    return FK_OK


@njit(cache=True, inline="always")
def task_inertia_into(jac, platform_mass, platform_inertia, carriage_mass,
                      out):  # pragma: no cover - compiled
    """Write the rigid task-space inertia M = M_p + Jᵀ diag(m_c) J into ``out``.

    Args:
        jac: the Jacobian, shape (L, 3).
        platform_mass: m_p [kg].
        platform_inertia: I_z [kg·m²].
        carriage_mass: per-limb moving masses m_c [kg], shape (L,).
        out: output M, shape (3, 3), symmetric ([kg], [kg·m], [kg·m²] blocks).
    """
    m00, m11, m22 = platform_mass, platform_mass, platform_inertia
    m01 = m02 = m12 = 0.0
    for i in range(jac.shape[0]):
        mc = carriage_mass[i]
        m00 += mc * jac[i, 0] * jac[i, 0]
        m11 += mc * jac[i, 1] * jac[i, 1]
        m22 += mc * jac[i, 2] * jac[i, 2]
        m01 += mc * jac[i, 0] * jac[i, 1]
        m02 += mc * jac[i, 0] * jac[i, 2]
        m12 += mc * jac[i, 1] * jac[i, 2]
    out[0, 0], out[1, 1], out[2, 2] = m00, m11, m22
    out[0, 1] = out[1, 0] = m01
    out[0, 2] = out[2, 0] = m02
    out[1, 2] = out[2, 1] = m12


__all__ = ["COEF_AX", "COEF_AY", "COEF_ALPHA", "COEF_BETA", "COEF_K", "FK_OK",
           "FK_OUT_OF_RANGE", "jacobian_into", "jacobian_phi", "null_vector_into",
           "paper_forward_into", "task_inertia_into"]
