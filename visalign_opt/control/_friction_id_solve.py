"""Compiled read-out of the online friction identification (numba): the normal equations solved.

:func:`solve` turns the per-carriage normal matrices that :mod:`._friction_id_kernels`
accumulates into posterior means, covariances and evidences, one per Stribeck candidate;
:func:`release_offset` marginalises the offset out of them. The state layout is the one fixed
in :mod:`._friction_id_kernels`; the maths is explained in :mod:`.friction_id`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._friction_id_kernels import S_NEFF, z_offset_jit


@njit(cache=True)
def solve(st, k_grid, prior_info, prior_mean, noise0, dof0, log_vs_prior, out_theta,
          out_cov, out_logev, out_sigma2):  # pragma: no cover - compiled
    """Solve every carriage's sub-model for every Stribeck candidate.

    Sub-model m uses the regressors (s, s·ē_m, v̄, −1, r̄); the parameters θ are
    (F_c, F_s − F_c, σ, b, κ).

    Args:
        st: the state (its normal matrices).
        k_grid: number of candidates K.
        prior_info: prior information matrix (5, 5) in units of 1/θ².
        prior_mean: prior mean θ₀ (4, 5) per carriage.
        noise0: prior guess of a window's noise standard deviation [N].
        dof0: weight of that guess, in windows.
        log_vs_prior: log prior weight of each candidate (K,).
        out_theta: (4, K, 5) posterior means.
        out_cov: (4, K, 5, 5) posterior covariances.
        out_logev: (4, K) log evidence + log prior of each candidate.
        out_sigma2: (4,) the noise variance used per carriage [N²].
    """
    p1 = k_grid + 5
    zo0 = z_offset_jit(k_grid)
    idx = np.empty(5, dtype=np.int64)
    for i in range(4):
        zo = zo0 + i * p1 * p1
        z = st[zo:zo + p1 * p1].reshape((p1, p1))
        n_used = st[S_NEFF + i]
        yy = z[p1 - 1, p1 - 1]
        # pass 1: the noise level of the best candidate with the prior guess
        sigma2 = noise0 * noise0
        a = np.empty((5, 5))
        low = np.empty((5, 5))
        r = np.empty(5)
        th = np.empty(5)
        cov = np.empty((5, 5))
        col = np.empty(5)
        for rep in range(2):
            best_rss = 1e300
            for m in range(k_grid):
                idx[0], idx[1], idx[2], idx[3], idx[4] = 0, 1 + m, k_grid + 1, k_grid + 2, \
                    k_grid + 3
                th0 = prior_mean[i]
                for p in range(5):
                    r[p] = z[idx[p], p1 - 1] / sigma2
                    for qq in range(5):
                        a[p, qq] = z[idx[p], idx[qq]] / sigma2 + prior_info[p, qq]
                        r[p] += prior_info[p, qq] * th0[qq]
                logdet = _cholesky5(a, low)
                _chol_solve5(low, r, th)
                for j in range(5):  # the covariance, column by column
                    for p in range(5):
                        col[p] = 1.0 if p == j else 0.0
                    _chol_solve5(low, col, col)
                    for p in range(5):
                        cov[p, j] = col[p]
                # data residual Σ(y − φθ)² = yy − 2θᵀ(Zφy) + θᵀ Zφφ θ
                rss = yy
                pen = 0.0
                for p in range(5):
                    rss -= 2.0 * th[p] * z[idx[p], p1 - 1]
                    for qq in range(5):
                        rss += th[p] * z[idx[p], idx[qq]] * th[qq]
                        pen += (th[p] - th0[p]) * prior_info[p, qq] * (th[qq] - th0[qq])
                rss = max(rss, 0.0)
                out_theta[i, m] = th
                out_cov[i, m] = cov
                out_logev[i, m] = -0.5 * (rss / sigma2 + pen + logdet) + log_vs_prior[m]
                if rss < best_rss:
                    best_rss = rss
            if rep == 0:
                sigma2 = (best_rss + dof0 * noise0 * noise0) / max(n_used - 5.0 + dof0, 1.0)
        out_sigma2[i] = sigma2


@njit(cache=True)
def _cholesky5(a, low):  # pragma: no cover - compiled
    """Cholesky factor of the symmetric positive definite (5, 5) ``a`` into ``low``; log det a."""
    logdet = 0.0
    for j in range(5):
        d = a[j, j]
        for k in range(j):
            d -= low[j, k] * low[j, k]
        d = math.sqrt(max(d, 1e-300))
        low[j, j] = d
        logdet += 2.0 * math.log(d)
        for i in range(j + 1, 5):
            v = a[i, j]
            for k in range(j):
                v -= low[i, k] * low[j, k]
            low[i, j] = v / d
        for i in range(j):
            low[i, j] = 0.0
    return logdet


@njit(cache=True)
def _chol_solve5(low, b, x):  # pragma: no cover - compiled
    """Solve L Lᵀ x = b for (5,) vectors (``x`` may be ``b``)."""
    for i in range(5):
        v = b[i]
        for k in range(i):
            v -= low[i, k] * x[k]
        x[i] = v / low[i, i]
    for i in range(4, -1, -1):
        v = x[i]
        for k in range(i + 1, 5):
            v -= low[k, i] * x[k]
        x[i] = v / low[i, i]


@njit(cache=True)
def release_offset(st, k_grid):  # pragma: no cover - compiled
    """Marginalise the offset b out of every carriage's normal equations.

    What the data said about the other parameters given *some* constant offset stays; what
    they said about the offset itself goes (a new process force, a re-fixtured stage).
    Z ← Z − Z[:, b] Z[b, :] / Z[b, b].
    """
    p1 = k_grid + 5
    zo0 = z_offset_jit(k_grid)
    jb = k_grid + 2
    for i in range(4):
        zo = zo0 + i * p1 * p1
        z = st[zo:zo + p1 * p1].reshape((p1, p1))
        d = z[jb, jb]
        if d <= 0.0:
            continue
        col = z[:, jb].copy()
        for a in range(p1):
            for b in range(p1):
                z[a, b] -= col[a] * col[b] / d
