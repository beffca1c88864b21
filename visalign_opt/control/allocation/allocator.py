"""The allocator: the per-step QP built once, filled and solved every control period.

See the package docstring for the QP. :class:`RedundantAllocator` preallocates the QP data,
compiles its fill kernel and builds a persistent backend in ``__init__``; per step
:meth:`~RedundantAllocator.allocate_fast` overwrites the data in place, hands the backend a
hint of what changed and checks the answer. :func:`allocate` is the one-off convenience.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

import numpy as np

from ..._validate import as_array, finite, positive
from ...exceptions import AllocationInfeasible, InputError, ParameterError
from ...params import PlantParams
from ...pose import Pose2D
from ...stage import Stage
from ...stage.kinematics import signed_minors
from ._kernels import SCRATCH_SHAPE, fill_kernel, pack_config, post_kernel
from .backends import Backend, backend_name, make_backend
from .problem import (
    BIG,
    CHANGED_ALL,
    CHANGED_G,
    CHANGED_H,
    AllocationProblem,
    AllocationResult,
    Constraint,
    Objective,
)

# bit of RedundantAllocator._changed, beside CHANGED_H/CHANGED_G: the backend last solved the
# copy of a recorded problem (solve_problem), not the live data
_SAW_RECORDED = 4
_clock = time.perf_counter


class _QPData:
    """One QP's preallocated data, bounds stacked DAQP-style: bl ≤ (u, G u) ≤ bu.

    Attributes:
        H: Hessian, shape (4, 4).
        c: linear term, shape (4,).
        G: stroke rows, shape (4, 4).
        bl: lower bounds of (u, G u) [N], shape (8,).
        bu: upper bounds of (u, G u) [N], shape (8,).
        jac: J at the estimated pose, shape (4, 3).
        n: the unit internal mode, shape (4,).
        wrench: desired wrench w* [N, N, N·m], shape (3,).
        target: commanded internal force f* [N].
    """

    __slots__ = ("H", "c", "G", "bl", "bu", "jac", "n", "wrench", "target")

    def __init__(self, lb: np.ndarray, ub: np.ndarray) -> None:
        # zeros, not empty: the fill kernel writes H and G only where they differ from their
        # previous values, so a NaN left in recycled memory would never be overwritten
        self.H = np.zeros((4, 4))
        self.c = np.zeros(4)
        self.G = np.zeros((4, 4))
        self.bl = np.concatenate([lb, np.full(4, -BIG)])
        self.bu = np.concatenate([ub, np.full(4, BIG)])
        self.jac = np.zeros((4, 3))
        self.n = np.zeros(4)
        self.wrench = np.zeros(3)
        self.target = 0.0

    def problem(self) -> AllocationProblem:
        """A copy of the data as an :class:`AllocationProblem`."""
        return AllocationProblem(
            Objective(self.H.copy(), self.c.copy()), self.bl[:4].copy(), self.bu[:4].copy(),
            Constraint(self.G.copy(), self.bl[4:].copy(), self.bu[4:].copy()),
            self.jac.copy(), self.n.copy(), self.wrench.copy(), self.target)


def _differ(a: _QPData, b: _QPData | AllocationProblem) -> int:
    """CHANGED_H / CHANGED_G bits for the H and G that differ between two QPs."""
    if isinstance(b, AllocationProblem):
        h, g = b.objective.H, b.rows.G
    else:
        h, g = b.H, b.G
    return ((0 if np.array_equal(a.H, h) else CHANGED_H)
            | (0 if np.array_equal(a.G, g) else CHANGED_G))


class RedundantAllocator:
    """Per-step force allocation for a four-limb stage (built once, solved every period).

    Args:
        stage: the controller's nominal stage model (4 limbs).
        params: nominal plant parameters (masses and the force limit).
        dt: control period [s].
        backend: ``"daqp"`` (default), ``"active-set"``, ``"osqp"`` or ``"qpsolvers:NAME"``
            (or a :class:`~visalign_opt.control.allocation.backends.Backend`).
        failed: indices (0..3) or names (``"X"``) of failed actuators: bounds [0, 0].
        reserve: force kept in reserve below the force limit [N].
        internal_weight: ρ relative to wrench tracking [-]; tracking wins when they conflict.
            Scaled by 1e-2 when an actuator has failed (the wrench then sets the internal
            force).
        smoothness: ε relative to wrench tracking [-].
        stroke_margin: distance kept from the ±stroke hard stop [m].
        brake_accel: joint deceleration the braking-distance bound assumes [m/s²].
        cbf_rate: discrete control-barrier rate γ in (0, 1]: per step the free distance to
            the limit may shrink by at most this fraction.
        velocity_limit: optional joint-speed limit [m/s].
        strict: raise :class:`AllocationInfeasible` instead of falling back.
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = 1e-3, *,
                 backend: str | Backend = "daqp", failed: Iterable[int | str] = (),
                 reserve: float = 0.0, internal_weight: float = 1e-2, smoothness: float = 1e-4,
                 stroke_margin: float = 20e-6, brake_accel: float = 5.0, cbf_rate: float = 0.2,
                 velocity_limit: float | None = None, strict: bool = False) -> None:
        if not isinstance(stage, Stage) or stage.n_limbs != 4:
            raise ParameterError("the allocator needs a 4-limb Stage", name="stage")
        params = PlantParams() if params is None else params
        self.stage = stage
        self.params = params
        self.dt = positive(dt, "dt")
        self.strict = bool(strict)
        self.failed = _failed_indices(failed, stage.names)
        reserve = positive(reserve, "reserve", allow_zero=True)
        umax = params.force_limit - reserve
        if umax <= 0:
            raise ParameterError(f"reserve must be below the force limit {params.force_limit} N",
                                 name="reserve", value=reserve)
        self.internal_weight = positive(internal_weight, "internal_weight", allow_zero=True)
        self.smoothness = positive(smoothness, "smoothness", allow_zero=True)
        margin = positive(stroke_margin, "stroke_margin", allow_zero=True)
        if margin >= stage.stroke:
            raise ParameterError("stroke_margin must be below the stroke", name="stroke_margin",
                                 value=stroke_margin)
        gamma = positive(cbf_rate, "cbf_rate")
        if gamma > 1.0:
            raise ParameterError("cbf_rate must be in (0, 1]", name="cbf_rate", value=cbf_rate)
        vlim = math.inf if velocity_limit is None else positive(velocity_limit,
                                                                 "velocity_limit")
        self._coef = np.ascontiguousarray(stage.ik_coefficients)  # (4, 5): J and n per step
        # Jacobian pieces of the nominal stage, rows col0, col90, null0, null90: column 3 of J
        # is cos φ·col0 + sin φ·col90 and the unnormalised null vector (signed 3x3 minors) is
        # cos φ·null0 + sin φ·null90. The fill kernel computes both from the IK coefficients;
        # these rows are kept for the task-space controller's kernel.
        jac0 = stage.jacobian(Pose2D())
        jac90 = stage.jacobian(Pose2D(0.0, 0.0, math.pi / 2))
        self._geo = np.array([jac0[:, 2], jac90[:, 2], signed_minors(jac0),
                              signed_minors(jac90)])
        self._w = np.zeros(3)  # W, per step: 1/‖J col‖² per wrench component
        self._mass_c = np.full(4, params.carriage_mass)
        rho = self.internal_weight * (1e-2 if self.failed else 1.0)
        self._cfg = pack_config(internal_weight=rho, smoothness=self.smoothness,
                                platform_mass=params.platform_mass,
                                platform_inertia=params.inertia, room=stage.stroke - margin,
                                brake_accel=positive(brake_accel, "brake_accel"),
                                rate=gamma / self.dt, dt=self.dt, velocity_limit=vlim)
        self.backend_name = backend_name(backend)
        self._backend = make_backend(backend, 4, 4)
        lb, ub = np.full(4, -umax), np.full(4, umax)
        for i in self.failed:
            lb[i] = ub[i] = 0.0
        self._live = _QPData(lb, ub)  # the per-step problem
        self._recorded = _QPData(lb, ub)  # scratch copy of a problem given to solve_problem
        self._live.jac[:] = jac0
        # bits CHANGED_H/CHANGED_G: H/G may differ from what the backend last saw; plus
        # _SAW_RECORDED, and then _recorded_changed holds the bits relative to that copy
        self._changed = CHANGED_ALL
        self._recorded_changed = CHANGED_ALL
        self._zeros4 = np.zeros(4)
        self._work = np.zeros(SCRATCH_SHAPE)  # the fill kernel's work array
        self.u_prev = np.zeros(4)
        live = self._live
        fill_kernel(0.0, live.wrench, 0.0, self._zeros4, self._zeros4, True, self._coef,
                    self._w, self._mass_c, self._cfg, self.u_prev, live.jac, live.n, live.H,
                    live.c, live.G, live.bl.copy(), live.bu.copy(), self._work)  # compile

    @property
    def force_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper motor-force bounds [N], each shape (4,)."""
        return self._live.bl[:4].copy(), self._live.bu[:4].copy()

    # -- public API ------------------------------------------------------------------------
    def reset(self, u_prev: object = None) -> None:
        """Forget the previous command (smoothness anchor); zeros unless given [N], (4,)."""
        self.u_prev = np.zeros(4) if u_prev is None else as_array(u_prev, "u_prev", (4,)).copy()

    def build(self, pose: Pose2D, wrench: object, *, internal_target: float = 0.0,
              q: object = None, qd: object = None) -> AllocationProblem:
        """Assemble the QP for one step without solving it (a copy of the solver data).

        Args:
            pose: estimated platform pose.
            wrench: desired platform wrench w* [N, N, N·m], shape (3,).
            internal_target: commanded internal force f* = nᵀu [N].
            q: estimated joint positions [m], shape (4,); with ``qd`` enables stroke rows.
            qd: estimated joint velocities [m/s], shape (4,).
        """
        self._fill(*self._checked(pose, wrench, internal_target, q, qd))
        return self._live.problem()

    def allocate(self, pose: Pose2D, wrench: object, *, internal_target: float = 0.0,
                 q: object = None, qd: object = None) -> AllocationResult:
        """Solve one step's allocation (see :meth:`build` for the arguments).

        Returns:
            The result; in lenient mode always finite forces within the bounds.

        Raises:
            AllocationInfeasible: in strict mode, when the QP has no solution (the problem
                and the lenient mode's result are attached).
        """
        return self.allocate_fast(*self._checked(pose, wrench, internal_target, q, qd))

    def allocate_fast(self, phi: float, wrench: np.ndarray, internal_target: float,
                      q: np.ndarray | None, qd: np.ndarray | None) -> AllocationResult:
        """:meth:`allocate` without input validation, for the control loop's hot path.

        Args:
            phi: estimated platform rotation [rad].
            wrench: desired wrench [N, N, N·m], shape (3,), finite.
            internal_target: commanded internal force [N].
            q: joint positions [m], shape (4,), or None (no stroke rows).
            qd: joint velocities [m/s], shape (4,), or None.
        """
        self._fill(phi, wrench, internal_target, q, qd)
        changed, self._changed = self._changed, 0  # backends ignore the _SAW_RECORDED bit
        return self._solve(self._live, changed)

    def last_problem(self) -> AllocationProblem:
        """A copy of the QP data of the most recent :meth:`allocate` / :meth:`build`."""
        return self._live.problem()

    def solve_problem(self, problem: AllocationProblem) -> AllocationResult:
        """Solve a problem made by :meth:`build` (e.g. a recorded one) with this backend.

        The force bounds are the problem's. The problem is copied into scratch buffers of its
        own: the live per-step data, :meth:`last_problem` and the smoothness anchor are left
        as they were.
        """
        d = self._recorded
        if self._changed & _SAW_RECORDED:  # the backend holds the previous recorded problem
            changed = self._recorded_changed | _differ(d, problem)
        else:
            changed = (self._changed & CHANGED_ALL) | _differ(self._live, problem)
        np.copyto(d.H, problem.objective.H)
        np.copyto(d.c, problem.objective.c)
        np.copyto(d.G, problem.rows.G)
        d.bl[:4], d.bl[4:] = problem.lb, problem.rows.lo
        d.bu[:4], d.bu[4:] = problem.ub, problem.rows.hi
        np.copyto(d.jac, problem.jacobian)
        np.copyto(d.n, problem.internal_mode)
        np.copyto(d.wrench, problem.wrench)
        d.target = problem.internal_target
        self._changed = 0  # _solve sets CHANGED_ALL when the backend failed
        try:
            return self._solve(d, changed, False, problem)
        finally:
            failed = self._changed != 0
            self._recorded_changed = CHANGED_ALL if failed else 0
            self._changed = _SAW_RECORDED | (CHANGED_ALL if failed else _differ(d, self._live))

    # -- internals ---------------------------------------------------------------------------
    def _checked(self, pose, wrench, internal_target, q, qd):
        if not isinstance(pose, Pose2D):
            raise InputError(f"pose must be a Pose2D, got {type(pose).__name__}", name="pose")
        w = as_array(wrench, "wrench", (3,))
        f = finite(internal_target, "internal_target")  # [N]
        if (q is None) != (qd is None):
            raise InputError("q and qd must be given together (stroke rows need both)",
                             name="q")
        if q is not None:
            q = as_array(q, "q", (4,))
            qd = as_array(qd, "qd", (4,))
        return pose.phi, w, f, q, qd

    def _fill(self, phi: float, wrench: np.ndarray, target: float,
              q: np.ndarray | None, qd: np.ndarray | None) -> None:
        """Overwrite the preallocated QP data for this step.

        ½uᵀHu + cᵀu = ‖Jᵀu − w‖²_W + ρ(nᵀu − f)² + ε‖u − u_prev‖² + const. Stroke rows
        bound the next joint velocity q̇⁺ = q̇ + dt·A u, A = J M⁻¹ Jᵀ (rigid; friction
        neglected: it opposes motion, so the prediction over-estimates the approach speed),
        by min(√(2 a d), γ d / dt, v_max) with d the room left before stroke − margin.
        """
        d = self._live
        d.wrench[:] = wrench
        d.target = target
        rows_on = q is not None
        zeros = self._zeros4
        self._changed |= fill_kernel(phi, d.wrench, target, q if rows_on else zeros,
                                     qd if rows_on else zeros, rows_on, self._coef, self._w,
                                     self._mass_c, self._cfg, self.u_prev, d.jac, d.n, d.H,
                                     d.c, d.G, d.bl, d.bu, self._work)

    def _solve(self, d: _QPData, changed: int, anchor: bool = True,
               problem: AllocationProblem | None = None) -> AllocationResult:
        """Solve the QP in ``d`` and check the answer; fall back when that fails.

        Args:
            d: the QP data (live or scratch).
            changed: the backend's hint, bits CHANGED_H / CHANGED_G.
            anchor: make the answer the next smoothness anchor ``u_prev``.
            problem: the problem to attach to an error (default: a copy of ``d``).
        """
        t0 = _clock()
        try:
            u = self._backend.solve(d.H, d.c, d.G, d.bl, d.bu, changed)
        except Exception as err:  # a foreign solver error is a failed solve here
            return self._recover(d, t0, anchor, problem, err)
        if u is None:
            return self._recover(d, t0, anchor, problem, None)
        residual = np.empty(3)
        active = np.empty(8, dtype=np.bool_)
        internal, limited = post_kernel(u, d.jac, d.n, d.wrench, d.G, d.bl, d.bu, residual,
                                        active)
        if math.isnan(internal):  # u not finite
            return self._recover(d, t0, anchor, problem, None)
        solve_time = _clock() - t0
        if anchor:
            self.u_prev = u
        return AllocationResult(True, u, residual, internal, active, solve_time, "optimal",
                                limited)

    def _recover(self, d: _QPData, t0: float, anchor: bool, problem: AllocationProblem | None,
                 error: Exception | None) -> AllocationResult:
        """After a failed solve: the fallback command, or (strict) AllocationInfeasible."""
        self._changed = CHANGED_ALL  # the backend's workspace is suspect: resend everything
        u, status = self._fallback(d)
        residual = np.empty(3)
        active = np.empty(8, dtype=np.bool_)
        internal, limited = post_kernel(u, d.jac, d.n, d.wrench, d.G, d.bl, d.bu, residual,
                                        active)
        result = AllocationResult(False, u, residual, internal, active, _clock() - t0, status,
                                  limited)
        if self.strict:
            problem = d.problem() if problem is None else problem
            if error is not None:
                raise AllocationInfeasible(f"backend {self.backend_name!r} failed: {error}",
                                           problem=problem, result=result) from error
            raise AllocationInfeasible(
                "allocation QP infeasible: the stroke/velocity rows cannot be met within the "
                "force bounds (stage too fast near a stop?); use strict=False to get the best "
                "force-feasible command (attached here as .result)", problem=problem,
                result=result)
        if anchor:
            self.u_prev = u
        return result

    def _fallback(self, d: _QPData) -> tuple[np.ndarray, str]:
        """Best force-feasible command: rows relaxed to what the box allows, else dropped."""
        G, lb, ub = d.G, d.bl[:4], d.bu[:4]
        reach_lo = np.minimum(G * lb, G * ub).sum(axis=1)
        reach_hi = np.maximum(G * lb, G * ub).sum(axis=1)
        relaxed = (np.concatenate([lb, np.minimum(d.bl[4:], reach_hi)]),
                   np.concatenate([ub, np.maximum(d.bu[4:], reach_lo)]))
        dropped = (np.concatenate([lb, np.full(4, -BIG)]), np.concatenate([ub, np.full(4, BIG)]))
        for (bl, bu), status in ((relaxed, "relaxed_rows"), (dropped, "bounds_only")):
            try:
                u = self._backend.solve(d.H, d.c, G, bl, bu, CHANGED_ALL)
            except Exception:  # noqa: BLE001 - try the next, weaker problem
                u = None
            if u is not None and np.all(np.isfinite(u)):
                return u, status
        # last resort, always defined: the previous command clipped to the bounds
        return np.clip(np.nan_to_num(self.u_prev), lb, ub), "bounds_only"


def _failed_indices(failed: Iterable[int | str], names: tuple[str, ...]) -> tuple[int, ...]:
    """Indices of the failed actuators, from indices or joint names; at most one."""
    out = []
    for item in failed:
        if isinstance(item, str):
            if item not in names:
                raise ParameterError(f"unknown actuator {item!r}; names are {names}",
                                     name="failed", value=item)
            out.append(names.index(item))
        elif (isinstance(item, int | np.integer) and not isinstance(item, bool)
              and 0 <= int(item) < len(names)):
            out.append(int(item))
        else:
            raise ParameterError(f"failed actuators are indices 0..{len(names) - 1} or names "
                                 f"{names}, got {item!r}", name="failed", value=item)
    if len(set(out)) > 1:
        raise ParameterError("at most one actuator may fail: three are needed for 3 DOF",
                             name="failed", value=tuple(failed))
    return tuple(sorted(set(out)))


def allocate(stage: Stage, pose: Pose2D, wrench: object, *, internal_target: float = 0.0,
             params: PlantParams | None = None, backend: str | Backend = "daqp",
             failed: Iterable[int | str] = ()) -> AllocationResult:
    """One-off allocation without stroke rows (convenience; loops keep an allocator).

    Args:
        stage: the nominal stage (4 limbs).
        pose: estimated platform pose.
        wrench: desired platform wrench w* [N, N, N·m], shape (3,).
        internal_target: commanded internal force f* [N].
        params: nominal plant parameters (default ``PlantParams()``).
        backend: QP backend name (see :class:`RedundantAllocator`).
        failed: failed actuators (indices or names).
    """
    alloc = RedundantAllocator(stage, params, backend=backend, failed=failed, smoothness=0.0)
    return alloc.allocate(pose, wrench, internal_target=internal_target)


__all__ = ["RedundantAllocator", "allocate"]
