"""Persistent QP solvers for the fixed-structure allocation QP, chosen by name.

Every backend takes the data in DAQP's convention, ``bl ≤ (u, G u) ≤ bu`` with ``bl`` and
``bu`` of length n + m (the first n entries simple bounds on u, the rest bounds on the rows of
G; |bound| ≥ 1e19 means absent), keeps whatever it can between calls and returns the minimiser
or None. Names (:data:`BACKENDS`, :class:`Backend`):

- ``"daqp"``: a ``daqp.Model`` set up once, ``update`` per step (the default, ~3–4 µs);
- ``"active-set"``: the compiled Goldfarb–Idnani solver of :mod:`.active_set`;
- ``"osqp"``: ``osqp.OSQP`` set up once (fixed dense pattern), ``update`` + warm start;
- ``"qpsolvers:NAME"`` (or a bare ``NAME``): ``qpsolvers.solve_qp`` afresh each step, for
  comparison with any installed solver.

A solver's "optimal" is not taken on trust: the allocator checks the returned u against the
bounds and rows (DESIGN §6c).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from enum import Enum
from typing import Any, Protocol

import numpy as np

from ...exceptions import ParameterError
from .active_set import ActiveSetBackend
from .problem import BIG, CHANGED_ALL, CHANGED_G, CHANGED_H


class QPBackend(Protocol):
    """A persistent solver for ½uᵀHu + cᵀu s.t. bl ≤ (u, G u) ≤ bu.

    Attributes:
        exact: the solver is an exact (active-set) method rather than a first-order one.
    """

    exact: bool

    def solve(self, H: np.ndarray, c: np.ndarray, G: np.ndarray, bl: np.ndarray,
              bu: np.ndarray, changed: int = CHANGED_ALL) -> np.ndarray | None:
        """Return the minimiser (4,), or None when the solver reports failure.

        Args:
            H: Hessian, shape (n, n).
            c: linear term, shape (n,).
            G: row matrix, shape (m, n).
            bl: lower bounds of (u, G u), shape (n + m,).
            bu: upper bounds of (u, G u), shape (n + m,).
            changed: a hint: bit :data:`CHANGED_H` set when H changed since the last call,
                bit :data:`CHANGED_G` for G; other bits carry no meaning here.
        """
        ...


class Backend(str, Enum):
    """The persistent backends by name (``"qpsolvers:NAME"`` names are not listed).

    Members are strings: ``Backend.DAQP == "daqp"``.
    """

    DAQP = "daqp"
    ACTIVE_SET = "active-set"
    OSQP = "osqp"


class DaqpBackend:
    """DAQP, a dual active-set solver: ``daqp.Model`` set up once, ``update`` per step.

    Args:
        n: number of variables.
        m: number of two-sided rows.
        **settings: DAQP settings (``daqp.Model().settings`` lists them); defaults here are
            ``eps_prox=0`` (H is positive definite) and ``primal_tol=1e-9``.
    """

    exact = True

    def __init__(self, n: int, m: int, **settings: Any) -> None:
        import daqp

        self._model = daqp.Model()
        known = self._model.settings
        unknown = sorted(set(settings) - set(known))
        if unknown:
            raise ParameterError(f"unknown DAQP settings {unknown}; available: "
                                 f"{', '.join(sorted(known))}", name="settings", value=unknown)
        self._settings = {"eps_prox": 0.0, "primal_tol": 1e-9, **settings}
        self._sense = np.zeros(n + m, dtype=np.int32)
        self._ready = False

    def solve(self, H, c, G, bl, bu, changed=CHANGED_ALL):  # noqa: D102 - see QPBackend
        if self._ready:
            self._model.update(H=H if changed & CHANGED_H else None, f=c,
                               A=G if changed & CHANGED_G else None, bupper=bu, blower=bl)
        else:
            self._model.setup(H, c, G, bu, bl, self._sense)
            settings = self._model.settings
            settings.update(self._settings)
            self._model.settings = settings
            self._ready = True
        x, _, flag, _ = self._model.solve()
        if flag < 1:
            self._ready = False  # rebuild the workspace after a failure
            return None
        return np.array(x)


class OsqpBackend:
    """OSQP set up once (dense sparsity pattern kept fixed), then ``update`` + warm start.

    Args:
        n: number of variables.
        m: number of two-sided rows.
        **settings: OSQP settings over the defaults here (eps 1e-9, no polishing, a fixed
            rho-update interval so that the answers do not depend on timing).
    """

    exact = False

    def __init__(self, n: int, m: int, **settings: Any) -> None:
        import osqp
        import scipy.sparse as sparse

        self._n = n
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        self._h_idx = (rows[order], cols[order])
        h_pattern = sparse.csc_matrix((np.ones(order.size), self._h_idx), shape=(n, n))
        a_pattern = sparse.csc_matrix(np.ones((n + m, n)))
        self._a = np.zeros((n + m, n), order="F")
        self._a[:n] = np.eye(n)
        # a fixed rho-update interval: OSQP's default (0) derives it from the measured set-up
        # time, which makes the iterates, and so the answers, differ from run to run
        opts = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": False, "warm_starting": True,
                "verbose": False, "max_iter": 20000, "adaptive_rho_interval": 25}
        opts.update(settings)
        self._solver = osqp.OSQP()
        self._solver.setup(P=h_pattern, q=np.zeros(n), A=a_pattern, l=-np.ones(n + m),
                           u=np.ones(n + m), **opts)

    def solve(self, H, c, G, bl, bu, changed=CHANGED_ALL):  # noqa: D102 - see QPBackend
        self._a[self._n:] = G
        self._solver.update(q=c, l=bl, u=bu, Px=H[self._h_idx], Ax=self._a.ravel(order="F"))
        res = self._solver.solve(raise_error=False)
        if res.info.status_val not in (1, 2):  # solved, solved inaccurate
            return None
        return np.array(res.x)


class QpsolversBackend:
    """``qpsolvers.solve_qp`` called afresh every step (what a naive loop does).

    Args:
        solver: a qpsolvers solver name (``"quadprog"``, ``"proxqp"``, ...).
        n: number of variables.
        **settings: solver settings over the defaults here (OSQP eps 1e-9, ProxQP 1e-10).
    """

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

    def solve(self, H, c, G, bl, bu, changed=CHANGED_ALL):  # noqa: D102 - see QPBackend
        n = self._n
        lo, hi = bl[n:], bu[n:]
        keep_hi, keep_lo = hi < BIG, lo > -BIG
        g = np.vstack([G[keep_hi], -G[keep_lo]])
        h = np.concatenate([hi[keep_hi], -lo[keep_lo]])
        if self._sparse:
            import scipy.sparse as sparse

            H, g = sparse.csc_matrix(H), sparse.csc_matrix(g)
        with warnings.catch_warnings():
            # qpsolvers calls OSQP's solve() without raise_error, which OSQP 1.x warns about
            warnings.filterwarnings("ignore", "The default value of raise_error",
                                    PendingDeprecationWarning)
            x = self._solve_qp(H, c, g if h.size else None, h if h.size else None, lb=bl[:n],
                               ub=bu[:n], solver=self._solver, **self._settings)
        return None if x is None else np.asarray(x, dtype=float)


#: factories of the persistent backends: (n, m, **settings) -> backend
_REGISTRY: dict[str, Callable[..., QPBackend]] = {
    Backend.DAQP.value: DaqpBackend,
    Backend.ACTIVE_SET.value: ActiveSetBackend,
    Backend.OSQP.value: OsqpBackend,
}
_QPSOLVERS_PREFIX = "qpsolvers:"

#: every backend name the benchmarks compare
BACKENDS = ("daqp", "active-set", "osqp", "qpsolvers:osqp", "qpsolvers:daqp", "qpsolvers:quadprog",
            "qpsolvers:proxqp")


def backend_name(name: str | Backend) -> str:
    """The plain string name of a backend (a :class:`Backend` member or a string)."""
    return name.value if isinstance(name, Backend) else name


def make_backend(name: str | Backend, n: int = 4, m: int = 4, **settings: Any) -> QPBackend:
    """Build a backend: ``"daqp"``, ``"active-set"``, ``"osqp"`` or ``"qpsolvers:SOLVER"``.

    Args:
        name: backend name or :class:`Backend`; a bare qpsolvers solver name (``"quadprog"``)
            also works.
        n: number of variables.
        m: number of two-sided rows.
        **settings: solver settings passed through.

    Raises:
        ParameterError: unknown or uninstalled solver, or settings the solver does not take.
    """
    if not isinstance(name, str):
        raise ParameterError(f"backend must be a name, got {name!r}", name="backend", value=name)
    key = backend_name(name)
    factory = _REGISTRY.get(key)
    if factory is not None:
        return factory(n, m, **settings)
    solver = key[len(_QPSOLVERS_PREFIX):] if key.startswith(_QPSOLVERS_PREFIX) else key
    return QpsolversBackend(solver, n, **settings)


__all__ = ["BACKENDS", "Backend", "DaqpBackend", "OsqpBackend", "QPBackend",
           "QpsolversBackend", "backend_name", "make_backend"]
