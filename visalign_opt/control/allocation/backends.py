"""Persistent QP solvers for the fixed-structure allocation QP, chosen by name.

Every backend takes the data in DAQP's convention, ``bl ≤ (u, G u) ≤ bu`` with ``bl`` and
``bu`` of length n + m (the first n entries simple bounds on u, the rest bounds on the rows of
G; ``|bound|`` ≥ 1e19 means absent), keeps whatever it can between calls and returns the minimiser
or None, with the reason in ``last_status`` (:data:`SOLVED` ... :data:`FAILED`). A solver's
own exception is re-raised as :class:`BackendError`, the only exception a solve may raise.
Names (:data:`BACKENDS`, :class:`Backend`):

- ``"daqp"``: a ``daqp.Model`` set up once, ``update`` per step (the default, ~3–4 µs);
- ``"active-set"``: the compiled Goldfarb–Idnani solver of :mod:`.active_set`;
- ``"osqp"``: ``osqp.OSQP`` set up once (fixed dense pattern), ``update`` + warm start;
- ``"qpsolvers:NAME"`` (or a bare ``NAME``): ``qpsolvers.solve_problem`` afresh each step, for
  comparison with any installed solver.

Every call is bounded (the ``time_limit`` argument [s] of each backend, default
:data:`DEFAULT_TIME_LIMIT`, is a guard against hangs, not a real-time deadline):

============================  ===============================================================
backend                       limits passed
============================  ===============================================================
``daqp``                      ``iter_limit`` 1000, ``time_limit``
``active-set``                64 constraint additions × 16 drops (fixed in the kernel); no
                              clock (the worst case is ~0.1 ms)
``osqp``                      ``max_iter`` 20000, ``time_limit``
``qpsolvers:osqp``            ``max_iter`` 20000, ``time_limit``
``qpsolvers:daqp``            ``iter_limit`` 1000, ``time_limit``
``qpsolvers:proxqp``          ``max_iter`` 20 outer iterations (ProxQP has no clock, and
                              qpsolvers does not pass ``max_iter_in``: each outer iteration
                              may take up to 1500 inner ones, so the worst case measured on
                              absurd data, 1e50 N wrenches, is ~0.4 s; normal problems need
                              ≤ 12 outer iterations)
``qpsolvers:quadprog``        none to set: the dual active-set method ends after finitely
                              many steps (tens of µs here)
============================  ===============================================================

A solver's "optimal" is not taken on trust: the allocator checks the returned u against the
bounds and rows (DESIGN §6c) and hands a backend only finite, non-crossing data.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Callable
from enum import Enum
from typing import Any, Protocol

import numpy as np

from ..._validate import count
from ...exceptions import ControlError, ParameterError
from .active_set import ActiveSetBackend
from .problem import BIG, CHANGED_ALL, CHANGED_G, CHANGED_H

#: ``last_status`` values of a backend
SOLVED = "solved"
SOLVED_INACCURATE = "solved_inaccurate"  # returned; the allocator's check decides
INFEASIBLE = "infeasible"
ITERATION_LIMIT = "iteration_limit"
TIME_LIMIT = "time_limit"
FAILED = "failed"

#: default wall-time limit of one solver call [s]: a guard against hangs, not a deadline (on a
#: loaded machine a 20000-iteration OSQP solve was seen to take 30 ms; the iteration limits
#: are the deterministic bound)
DEFAULT_TIME_LIMIT = 0.1
DAQP_ITER_LIMIT = 1000
OSQP_MAX_ITER = 20000
PROXQP_MAX_ITER = 20


class BackendError(ControlError):
    """A QP solver raised instead of returning; the solver's exception is the ``__cause__``.

    Attributes:
        backend: the backend's name.
    """

    def __init__(self, message: str, *, backend: str = "") -> None:
        super().__init__(message)
        self.backend = backend


class QPBackend(Protocol):
    """A persistent solver for ½uᵀHu + cᵀu s.t. bl ≤ (u, G u) ≤ bu.

    Attributes:
        exact: the solver is an exact (active-set) method rather than a first-order one.
        last_status: why the last :meth:`solve` returned what it did (:data:`SOLVED`,
            :data:`SOLVED_INACCURATE`, :data:`INFEASIBLE`, :data:`ITERATION_LIMIT`,
            :data:`TIME_LIMIT` or :data:`FAILED`).
    """

    exact: bool
    last_status: str

    def solve(self, H: np.ndarray, c: np.ndarray, G: np.ndarray, bl: np.ndarray,
              bu: np.ndarray, changed: int = CHANGED_ALL) -> np.ndarray | None:
        """Return the minimiser, a float64 array of shape (n,), or None on failure.

        Args:
            H: Hessian, shape (n, n).
            c: linear term, shape (n,).
            G: row matrix, shape (m, n).
            bl: lower bounds of (u, G u), shape (n + m,).
            bu: upper bounds of (u, G u), shape (n + m,).
            changed: a hint: bit :data:`CHANGED_H` set when H changed since the last call,
                bit :data:`CHANGED_G` for G; other bits carry no meaning here.

        Raises:
            BackendError: the solver raised (its exception is the cause).
        """
        ...

    def reset(self) -> None:
        """Forget warm-start state (called after a failed or unverified solve)."""
        ...


class Backend(str, Enum):
    """The persistent backends by name (``"qpsolvers:NAME"`` names are not listed).

    Members are strings: ``Backend.DAQP == "daqp"``.
    """

    DAQP = "daqp"
    ACTIVE_SET = "active-set"
    OSQP = "osqp"


def _time_limit(value: float | None) -> float:
    """A solver time limit [s]: a positive finite number (None: the default)."""
    if value is None:
        return DEFAULT_TIME_LIMIT
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            0.0 < float(value) < float("inf")):
        raise ParameterError(f"time_limit must be a positive number of seconds, got {value!r}",
                             name="time_limit", value=value)
    return float(value)


class DaqpBackend:
    """DAQP, a dual active-set solver: ``daqp.Model`` set up once, ``update`` per step.

    Args:
        n: number of variables.
        m: number of two-sided rows.
        time_limit: wall-time limit of one solve [s] (DAQP's ``time_limit``).
        **settings: DAQP settings (``daqp.Model().settings`` lists them); defaults here are
            ``eps_prox=0`` (H is positive definite), ``primal_tol=1e-9`` and
            ``iter_limit=1000`` (a solve here takes < 20 iterations).
    """

    exact = True
    _FLAGS = {-1: INFEASIBLE, -4: ITERATION_LIMIT}

    def __init__(self, n: int, m: int, *, time_limit: float | None = None,
                 **settings: Any) -> None:
        import daqp

        self._model = daqp.Model()
        known = self._model.settings
        unknown = sorted(set(settings) - set(known))
        if unknown:
            raise ParameterError(f"unknown DAQP settings {unknown}; available: "
                                 f"{', '.join(sorted(known))}", name="settings", value=unknown)
        self._settings = {"eps_prox": 0.0, "primal_tol": 1e-9, "iter_limit": DAQP_ITER_LIMIT,
                          "time_limit": _time_limit(time_limit), **settings}
        self._sense = np.zeros(n + m, dtype=np.int32)
        self._ready = False
        self.last_status = SOLVED

    def reset(self) -> None:
        """Set the model up afresh at the next solve (drops the working set)."""
        self._ready = False

    def solve(self, H, c, G, bl, bu, changed=CHANGED_ALL):  # noqa: D102 - see QPBackend
        if self._ready:
            # update() refuses data it finds invalid (bounds crossing) and keeps the old
            # problem, whose solution solve() would then return as optimal: check its flag
            flag = self._model.update(H=H if changed & CHANGED_H else None, f=c,
                                      A=G if changed & CHANGED_G else None, bupper=bu,
                                      blower=bl)
        else:
            flag, _ = self._model.setup(H, c, G, bu, bl, self._sense)
            if flag >= 0:
                settings = self._model.settings
                settings.update(self._settings)
                self._model.settings = settings
                self._ready = True
        if flag < 0:
            self._ready = False
            self.last_status = FAILED
            return None
        x, _, flag, _ = self._model.solve()
        if flag < 1:
            self._ready = False  # rebuild the workspace after a failure
            self.last_status = self._FLAGS.get(flag, FAILED)
            return None
        self.last_status = SOLVED
        return np.array(x)


class OsqpBackend:
    """OSQP set up once (dense sparsity pattern kept fixed), then ``update`` + warm start.

    Args:
        n: number of variables.
        m: number of two-sided rows.
        time_limit: wall-time limit of one solve [s] (OSQP's ``time_limit``).
        **settings: OSQP settings over the defaults here (eps 1e-9, no polishing, a fixed
            rho-update interval so that the answers do not depend on timing, ``max_iter``
            20000).
    """

    exact = False

    def __init__(self, n: int, m: int, *, time_limit: float | None = None,
                 **settings: Any) -> None:
        import osqp
        import scipy.sparse as sparse

        self._n, self._m = n, m
        self._errors: tuple[type[BaseException], ...] = (osqp.OSQPException,)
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
                "verbose": False, "max_iter": OSQP_MAX_ITER, "adaptive_rho_interval": 25,
                "time_limit": _time_limit(time_limit)}
        opts.update(settings)
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(P=h_pattern, q=np.zeros(n), A=a_pattern, l=-np.ones(n + m),
                               u=np.ones(n + m), **opts)
        except ValueError as err:  # unknown settings (OSQPException for invalid values)
            raise ParameterError(f"OSQP settings refused: {err}", name="settings",
                                 value=settings) from err
        except osqp.OSQPException as err:
            raise ParameterError(f"OSQP settings refused (error {err})", name="settings",
                                 value=settings) from err
        self._statuses = {1: SOLVED, 2: SOLVED_INACCURATE, 3: INFEASIBLE, 4: INFEASIBLE,
                          7: ITERATION_LIMIT, 8: TIME_LIMIT}
        self.last_status = SOLVED

    def reset(self) -> None:
        """Warm-start the next solve from zero (drops the previous iterate)."""
        self._solver.warm_start(x=np.zeros(self._n), y=np.zeros(self._n + self._m))

    def solve(self, H, c, G, bl, bu, changed=CHANGED_ALL):  # noqa: D102 - see QPBackend
        self._a[self._n:] = G
        try:
            self._solver.update(q=c, l=bl, u=bu, Px=H[self._h_idx],
                                Ax=self._a.ravel(order="F"))
            res = self._solver.solve(raise_error=False)
        except self._errors as err:
            self.last_status = FAILED
            raise BackendError(f"OSQP raised {type(err).__name__} {err}",
                               backend="osqp") from err
        self.last_status = self._statuses.get(res.info.status_val, FAILED)
        if self.last_status not in (SOLVED, SOLVED_INACCURATE):
            return None
        return np.array(res.x, dtype=float)


class QpsolversBackend:
    """``qpsolvers.solve_problem`` called afresh every step (what a naive loop does).

    Args:
        solver: a qpsolvers solver name (``"quadprog"``, ``"proxqp"``, ...).
        n: number of variables.
        time_limit: wall-time limit of one solve [s], for the solvers that take one (OSQP,
            DAQP); ProxQP is bounded by ``max_iter``, quadprog needs no bound (see the
            module docstring).
        **settings: solver settings over the defaults here (OSQP eps 1e-9 and ``max_iter``
            20000; ProxQP eps 1e-10 and ``max_iter`` 20; DAQP ``iter_limit`` 1000).

    Raises:
        ParameterError: the solver is not installed, or refuses the settings (tried once on
            a small problem here).
    """

    def __init__(self, solver: str, n: int, *, time_limit: float | None = None,
                 **settings: Any) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ParameterError(
                f"qpsolvers solver {solver!r} is not installed; available: "
                f"{', '.join(qpsolvers.available_solvers)}", name="backend", value=solver)
        self._qpsolvers = qpsolvers
        self._solver = solver
        self._n = n
        self._sparse = solver not in qpsolvers.dense_solvers
        limit = _time_limit(time_limit)
        defaults = {"osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": False,
                             "adaptive_rho_interval": 25, "max_iter": OSQP_MAX_ITER,
                             "time_limit": limit},
                    "proxqp": {"eps_abs": 1e-10, "max_iter": PROXQP_MAX_ITER},
                    "daqp": {"iter_limit": DAQP_ITER_LIMIT, "time_limit": limit}}
        self._settings = {**defaults.get(solver, {}), **settings}
        self.exact = solver in ("daqp", "quadprog", "proxqp")
        errors: list[type[BaseException]] = [qpsolvers.QPError]
        if solver == "osqp":
            import osqp

            errors.append(osqp.OSQPException)
        self._errors = tuple(errors)
        self.last_status = SOLVED
        try:  # refuse unknown settings now, not at the first control step
            self.solve(2.0 * np.eye(n), np.zeros(n), np.zeros((0, n)), -np.ones(n), np.ones(n))
        except (TypeError, BackendError) as err:
            raise ParameterError(f"qpsolvers solver {solver!r} refuses the settings "
                                 f"{sorted(self._settings)}: {err}", name="settings",
                                 value=settings) from err

    def reset(self) -> None:
        """Nothing persists between calls."""

    def _status(self, solution: Any) -> str:
        """The ``last_status`` of a failed qpsolvers solution."""
        info = (solution.extras or {}).get("info")
        if self._solver == "quadprog":  # it fails only on inconsistent constraints here
            return INFEASIBLE
        if self._solver == "proxqp" and info is not None:
            name = str(info.status)
            if "INFEASIBLE" in name:
                return INFEASIBLE
            return ITERATION_LIMIT if "MAX_ITER" in name else FAILED
        if self._solver == "osqp" and info is not None:
            return {3: INFEASIBLE, 4: INFEASIBLE, 7: ITERATION_LIMIT,
                    8: TIME_LIMIT}.get(info.status_val, FAILED)
        return FAILED

    def solve(self, H, c, G, bl, bu, changed=CHANGED_ALL):  # noqa: D102 - see QPBackend
        n = self._n
        lo, hi = bl[n:], bu[n:]
        keep_hi, keep_lo = hi < BIG, lo > -BIG
        g = np.vstack([G[keep_hi], -G[keep_lo]])
        h = np.concatenate([hi[keep_hi], -lo[keep_lo]])
        if self._sparse:
            import scipy.sparse as sparse

            H, g = sparse.csc_matrix(H), sparse.csc_matrix(g)
        problem = self._qpsolvers.Problem(H, c, g if h.size else None, h if h.size else None,
                                          lb=bl[:n], ub=bu[:n])
        with warnings.catch_warnings():
            # qpsolvers warns on every failed solve (reported here as last_status) and calls
            # OSQP's solve() without raise_error, which OSQP 1.x warns about
            warnings.simplefilter("ignore", UserWarning)
            warnings.filterwarnings("ignore", "The default value of raise_error",
                                    PendingDeprecationWarning)
            try:
                solution = self._qpsolvers.solve_problem(problem, solver=self._solver,
                                                         **self._settings)
            except self._errors as err:
                self.last_status = FAILED
                raise BackendError(f"qpsolvers {self._solver} raised {type(err).__name__}: "
                                   f"{err}", backend=f"qpsolvers:{self._solver}") from err
        if not solution.found or solution.x is None:
            self.last_status = self._status(solution)
            return None
        self.last_status = SOLVED
        return np.array(solution.x, dtype=float)  # a contiguous copy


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


def make_backend(name: str | Backend, n: int = 4, m: int = 4, *,
                 time_limit: float | None = None, **settings: Any) -> QPBackend:
    """Build a backend: ``"daqp"``, ``"active-set"``, ``"osqp"`` or ``"qpsolvers:SOLVER"``.

    Args:
        name: backend name or :class:`Backend`; a bare qpsolvers solver name (``"quadprog"``)
            also works.
        n: number of variables.
        m: number of two-sided rows.
        time_limit: wall-time limit of one solve [s] (default :data:`DEFAULT_TIME_LIMIT`),
            passed to the solvers that take one (see the module docstring).
        **settings: solver settings passed through.

    Raises:
        ParameterError: unknown or uninstalled solver, settings the solver does not take, or
            a time limit that is not a positive number.
    """
    if not isinstance(name, str):
        raise ParameterError(f"backend must be a name, got {name!r}", name="backend", value=name)
    key = backend_name(name)
    factory = _REGISTRY.get(key)
    n = count(n, "n", maximum=1000)
    m = count(m, "m", minimum=0, maximum=1000)
    limit = _time_limit(time_limit)  # checked here for every backend, used where it can be
    if factory is not None:
        return factory(n, m, time_limit=limit, **settings)
    solver = key[len(_QPSOLVERS_PREFIX):] if key.startswith(_QPSOLVERS_PREFIX) else key
    return QpsolversBackend(solver, n, time_limit=limit, **settings)


__all__ = ["BACKENDS", "DAQP_ITER_LIMIT", "DEFAULT_TIME_LIMIT", "FAILED", "INFEASIBLE",
           "ITERATION_LIMIT", "OSQP_MAX_ITER", "PROXQP_MAX_ITER", "SOLVED", "SOLVED_INACCURATE",
           "TIME_LIMIT", "Backend", "BackendError", "DaqpBackend", "OsqpBackend", "QPBackend",
           "QpsolversBackend", "backend_name", "make_backend"]
