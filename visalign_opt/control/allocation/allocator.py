"""The allocator: the per-step QP built once, filled and solved every control period.

See the package docstring for the QP. :class:`RedundantAllocator` preallocates the QP data,
compiles its fill kernel and builds a persistent backend in ``__init__``; per step
:meth:`~RedundantAllocator.allocate_fast` overwrites the data in place, checks it (finite,
bounds not crossing, rows within reach of the force bounds), hands the backend a hint of what
changed and verifies the answer against the bounds and rows (DESIGN §6c). A problem that
fails the data check never reaches the solver; an answer that fails the verification is not
used: the step then applies the safe command of :func:`~._safe_kernel.safe_kernel` with
``found=False`` (strict mode: :class:`~visalign_opt.exceptions.AllocationInfeasible`).
:func:`allocate` is the one-off convenience.

The preallocated QP data is :mod:`._qpdata`'s; the path without a verified solution (the
messages, the safe command, strict mode's error) is :mod:`._recovery`'s, a base class.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..._validate import as_array, finite, flag, positive
from ...exceptions import InputError, ParameterError
from ...params import PlantParams, as_plant_params
from ...pose import Pose2D
from ...stage import Stage
from ...stage.kinematics import as_stage, signed_minors
from ._kernels import (
    REJECT_SHAPE,
    REJECTED,
    SCRATCH_SHAPE,
    VIOLATION_NONFINITE,
    check_problem,
    fill_kernel,
    pack_config,
    post_kernel,
)
from ._qpdata import _differ, _QPData
from ._recovery import _clock, _Recovery
from ._safe_kernel import SAFE_STAGE_EXACT, safe_kernel
from .backends import INFEASIBLE, Backend, BackendError, backend_name, make_backend
from .problem import (
    CHANGED_ALL,
    STATUS_INFEASIBLE,
    STATUS_SOLVER_FAILED,
    STATUS_UNVERIFIED,
    AllocationProblem,
    AllocationResult,
)

# bit of RedundantAllocator._changed, beside CHANGED_H/CHANGED_G: the backend last solved the
# copy of a recorded problem (solve_problem), not the live data
_SAW_RECORDED = 4
_F64 = np.dtype(np.float64)


class RedundantAllocator(_Recovery):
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
        strict: raise :class:`AllocationInfeasible` instead of applying the safe command.
        time_limit: wall-time limit of one solver call [s] (default 0.1: a guard against
            hangs, not a deadline; set the control period for one), passed to the backends
            that take one; every backend also has an iteration limit (see :mod:`.backends`).
        solver_settings: settings passed to the backend's solver (names as the solver's).

    A result has ``found=True`` only when the backend's answer passed the check documented
    on :class:`~visalign_opt.control.allocation.AllocationResult`. Otherwise lenient mode
    applies (and anchors the smoothness term on) the safe command, and strict mode raises
    :class:`AllocationInfeasible` carrying the problem and that result.
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = 1e-3, *,
                 backend: str | Backend = "daqp", failed: Iterable[int | str] = (),
                 reserve: float = 0.0, internal_weight: float = 1e-2, smoothness: float = 1e-4,
                 stroke_margin: float = 20e-6, brake_accel: float = 5.0, cbf_rate: float = 0.2,
                 velocity_limit: float | None = None, strict: bool = False,
                 time_limit: float | None = None,
                 solver_settings: dict[str, Any] | None = None) -> None:
        stage = as_stage(stage, limbs=4)
        params = PlantParams() if params is None else as_plant_params(params)
        self.stage = stage
        self.params = params
        self.dt = positive(dt, "dt")
        self.strict = flag(strict, "strict")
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
        #: distance the stroke rows keep from the hard stops [m]
        self.stroke_margin = margin
        #: the stroke the rows let a joint reach, ±(stroke − stroke_margin) [m]
        self.usable_stroke = stage.stroke - margin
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
        self._backend = make_backend(backend, 4, 4, time_limit=time_limit,
                                     **(solver_settings or {}))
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
        self._safe_lo, self._safe_hi = np.zeros(8), np.zeros(8)  # the safe command's rows
        self.u_prev = np.zeros(4)
        live = self._live
        fill_kernel(0.0, np.zeros(3), 0.0, self._zeros4, self._zeros4, True, self._coef,
                    self._w, self._mass_c, self._cfg, self.u_prev, live.jac, live.n, live.H,
                    live.c, live.G, live.bl.copy(), live.bu.copy(), self._work,
                    live.wrench)  # warm the kernel
        # compile (or load) the rarely used kernels now, not at the first failed step
        check_problem(live.H, live.c, live.G, live.bl.copy(), live.bu.copy(), live.jac, live.n,
                      live.wrench, 0.0)
        safe_kernel(live.H, live.c, live.G, live.bl, live.bu, SAFE_STAGE_EXACT, np.zeros(4),
                    self._safe_lo, self._safe_hi)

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
            The result; ``found`` only when verified, and in lenient mode always finite
            forces within the bounds.

        Raises:
            InputError: an argument of the wrong type or shape, or not finite.
            AllocationInfeasible: in strict mode, when no verified solution exists (the
                problem and the lenient mode's result are attached).
        """
        return self.allocate_fast(*self._checked(pose, wrench, internal_target, q, qd))

    def allocate_fast(self, phi: float, wrench: np.ndarray, internal_target: float,
                      q: np.ndarray | None, qd: np.ndarray | None) -> AllocationResult:
        """:meth:`allocate` for the control loop's hot path: no argument conversion.

        Values that are not finite reals (NaN, inf, complex) are not an error here: they
        come from sensors and estimators, and give ``found=False``, status
        ``"nonfinite_input"`` and zero force (strict mode: :class:`AllocationInfeasible`).
        Other types (integer, read-only or non-contiguous arrays, Python ints) are converted
        on a slower path; a wrong shape raises.

        Args:
            phi: estimated platform rotation [rad].
            wrench: desired wrench [N, N, N·m], shape (3,), contiguous float64.
            internal_target: commanded internal force [N].
            q: joint positions [m], shape (4,), contiguous float64, or None (no stroke rows).
            qd: joint velocities [m/s], shape (4,), contiguous float64, or None.

        Raises:
            InputError: an argument of the wrong shape or not numeric.
            AllocationInfeasible: in strict mode, when no verified solution exists.
        """
        d = self._live
        rows_on = q is not None
        if type(phi) is bool or type(internal_target) is bool:  # the kernel would take 0/1
            self._coerced(phi, wrench, internal_target, q, qd)  # raises, naming it
        try:
            code = fill_kernel(phi, wrench, internal_target, q if rows_on else self._zeros4,
                               qd if rows_on else self._zeros4, rows_on, self._coef, self._w,
                               self._mass_c, self._cfg, self.u_prev, d.jac, d.n, d.H, d.c,
                               d.G, d.bl, d.bu, self._work, d.wrench)
            d.target = internal_target
        except TypeError:  # not the compiled types: convert (complex values become NaN)
            self.u_prev = np.array(self.u_prev, dtype=_F64)  # contiguous, as compiled
            code = self._fill(*self._coerced(phi, wrench, internal_target, q, qd))
        if code & REJECTED:
            if code & REJECT_SHAPE:  # raises the InputError naming the argument
                self._fill(*self._coerced(phi, wrench, internal_target, q, qd))
            self._changed |= code & CHANGED_ALL  # the backend has not seen these yet
            return self._rejected(d, code, True, None)
        changed, self._changed = self._changed | code, 0  # the backend ignores _SAW_RECORDED
        return self._solve(d, changed)

    def last_problem(self) -> AllocationProblem:
        """A copy of the QP data of the most recent :meth:`allocate` / :meth:`build`."""
        return self._live.problem()

    def solve_problem(self, problem: AllocationProblem) -> AllocationResult:
        """Solve a problem made by :meth:`build` (e.g. a recorded one) with this backend.

        The force bounds are the problem's. The problem is copied into scratch buffers of its
        own: the live per-step data, :meth:`last_problem` and the smoothness anchor are left
        as they were. The copy is checked like a live step's data (non-finite entries,
        crossing bounds, unreachable rows) before the solver sees it.

        Raises:
            InputError: not an :class:`AllocationProblem`, or arrays of the wrong shape or
                not real numbers (NaN and inf are the data check's business, not errors).
            AllocationInfeasible: in strict mode, when no verified solution exists.
        """
        if not isinstance(problem, AllocationProblem):
            raise InputError(f"problem must be an AllocationProblem, got "
                             f"{type(problem).__name__}", name="problem")
        H, c = (as_array(problem.objective.H, "problem.objective.H", (4, 4), finite=False),
                as_array(problem.objective.c, "problem.objective.c", (4,), finite=False))
        G, lo, hi = (as_array(problem.rows.G, "problem.rows.G", (4, 4), finite=False),
                     as_array(problem.rows.lo, "problem.rows.lo", (4,), finite=False),
                     as_array(problem.rows.hi, "problem.rows.hi", (4,), finite=False))
        lb, ub = (as_array(problem.lb, "problem.lb", (4,), finite=False),
                  as_array(problem.ub, "problem.ub", (4,), finite=False))
        jac = as_array(problem.jacobian, "problem.jacobian", (4, 3), finite=False)
        n = as_array(problem.internal_mode, "problem.internal_mode", (4,), finite=False)
        wrench = as_array(problem.wrench, "problem.wrench", (3,), finite=False)
        target = float(as_array(problem.internal_target, "problem.internal_target", (),
                                finite=False))
        d = self._recorded
        if self._changed & _SAW_RECORDED:  # the backend holds the previous recorded problem
            changed = self._recorded_changed | _differ(d, problem)
        else:
            changed = (self._changed & CHANGED_ALL) | _differ(self._live, problem)
        np.copyto(d.H, H)
        np.copyto(d.c, c)
        np.copyto(d.G, G)
        d.bl[:4], d.bl[4:] = lb, lo
        d.bu[:4], d.bu[4:] = ub, hi
        np.copyto(d.jac, jac)
        np.copyto(d.n, n)
        np.copyto(d.wrench, wrench)
        d.target = target
        self._changed = 0  # _solve sets CHANGED_ALL when the backend failed
        try:
            code = check_problem(d.H, d.c, d.G, d.bl, d.bu, d.jac, d.n, d.wrench, d.target)
            if code & REJECTED:
                self._changed = CHANGED_ALL  # the backend did not see this problem
                return self._rejected(d, code, False, problem)
            return self._solve(d, changed, False, problem)
        finally:
            failed = self._changed != 0
            self._recorded_changed = CHANGED_ALL if failed else 0
            self._changed = _SAW_RECORDED | (CHANGED_ALL if failed else _differ(d, self._live))

    # -- internals ---------------------------------------------------------------------------
    def _checked(self, pose, wrench, internal_target, q, qd):
        """The arguments of :meth:`allocate` / :meth:`build`, validated before any conversion.

        Raises:
            InputError: a pose that is not a :class:`Pose2D` with a finite rotation, arrays
                that are not finite real numbers of the right shape (complex, bool, strings,
                ragged nesting), a complex internal target, q without qd.
            ParameterError: an internal target that is not a finite real number.
        """
        if not isinstance(pose, Pose2D):
            raise InputError(f"pose must be a Pose2D, got {type(pose).__name__}", name="pose")
        for value, name in ((internal_target, "internal_target"), (pose.phi, "pose.phi")):
            if isinstance(value, complex | np.complexfloating) or (
                    isinstance(value, np.ndarray) and value.dtype.kind == "c"):
                raise InputError(f"{name} must be a real number, got complex {value!r}",
                                 name=name)  # numpy would drop the imaginary part
        if not isinstance(pose.phi, float | int) or not math.isfinite(pose.phi):
            raise InputError(f"pose.phi must be a finite real number, got {pose.phi!r}",
                             name="pose")
        w = as_array(wrench, "wrench", (3,))  # refuses complex, bool, strings, ragged lists
        f = finite(internal_target, "internal_target")  # [N]
        if (q is None) != (qd is None):
            raise InputError("q and qd must be given together (stroke rows need both)",
                             name="q")
        if q is not None:
            q = as_array(q, "q", (4,))
            qd = as_array(qd, "qd", (4,))
        return pose.phi, w, f, q, qd

    def _fill(self, phi: float, wrench: np.ndarray, target: float,
              q: np.ndarray | None, qd: np.ndarray | None) -> int:
        """Overwrite the preallocated QP data for this step; the fill kernel's code.

        ½uᵀHu + cᵀu = ‖Jᵀu − w‖²_W + ρ(nᵀu − f)² + ε‖u − u_prev‖² + const. Stroke rows
        bound the next joint velocity q̇⁺ = q̇ + dt·A u, A = J M⁻¹ Jᵀ (rigid; friction
        neglected: it opposes motion, so the prediction over-estimates the approach speed),
        by min(√(2 a d), γ d / dt, v_max) with d the room left before stroke − margin.

        Returns:
            CHANGED_* bits, plus REJECT_* bits when the data failed its check.

        Raises:
            InputError: an input of the wrong length.
        """
        d = self._live
        d.target = target
        rows_on = q is not None
        zeros = self._zeros4
        code = fill_kernel(phi, wrench, target, q if rows_on else zeros,
                           qd if rows_on else zeros, rows_on, self._coef, self._w,
                           self._mass_c, self._cfg, self.u_prev, d.jac, d.n, d.H, d.c, d.G,
                           d.bl, d.bu, self._work, d.wrench)
        if code & REJECT_SHAPE:
            for value, name, shape in ((wrench, "wrench", (3,)), (q, "q", (4,)),
                                       (qd, "qd", (4,)), (self.u_prev, "u_prev", (4,))):
                if value is not None:
                    as_array(value, name, shape, finite=False)
        self._changed |= code & CHANGED_ALL
        return code

    @staticmethod
    def _coerced(phi: Any, wrench: Any, target: Any, q: Any,
                 qd: Any) -> tuple[float, np.ndarray, float, np.ndarray | None,
                                   np.ndarray | None]:
        """allocate_fast's inputs as the fill kernel's types (its slow path).

        Complex values are replaced by NaN (then refused as not finite); anything that is not
        numeric, or of the wrong shape, raises :class:`InputError`.
        """
        def scalar(value: Any, name: str) -> float:
            if np.iscomplexobj(value):
                return math.nan
            return float(as_array(value, name, (), finite=False))

        def array(value: Any, name: str, shape: tuple[int]) -> np.ndarray:
            if isinstance(value, list | tuple) and any(isinstance(v, list | tuple)
                                                        for v in value):  # ragged or nested
                return np.array(as_array(value, name, shape, finite=False), dtype=_F64)
            if np.iscomplexobj(value):
                if np.shape(value) != shape:  # raise the shape error
                    as_array(np.zeros(np.shape(value)), name, shape)
                return np.full(shape, math.nan)
            return np.array(as_array(value, name, shape, finite=False), dtype=_F64)

        if (q is None) != (qd is None):
            raise InputError("q and qd must be given together (stroke rows need both)",
                             name="q")
        return (scalar(phi, "phi"), array(wrench, "wrench", (3,)),
                scalar(target, "internal_target"),
                None if q is None else array(q, "q", (4,)),
                None if qd is None else array(qd, "qd", (4,)))

    def _solve(self, d: _QPData, changed: int, anchor: bool = True,
               problem: AllocationProblem | None = None) -> AllocationResult:
        """Solve the checked QP in ``d`` and verify the answer; the safe command if not.

        Args:
            d: the QP data (live or scratch).
            changed: the backend's hint, bits CHANGED_H / CHANGED_G.
            anchor: make the answer the next smoothness anchor ``u_prev``.
            problem: the problem to attach to an error (default: a copy of ``d``).
        """
        t0 = _clock()
        backend = self._backend
        try:
            u = backend.solve(d.H, d.c, d.G, d.bl, d.bu, changed)
        except BackendError as err:
            return self._recover(d, t0, anchor, problem, STATUS_SOLVER_FAILED, str(err), err)
        if u is None:
            reason = getattr(backend, "last_status", "failed")
            status = STATUS_INFEASIBLE if reason == INFEASIBLE else STATUS_SOLVER_FAILED
            return self._recover(d, t0, anchor, problem, status,
                                 f"backend {self.backend_name!r} reported {reason!r}")
        residual = np.empty(3)
        active = np.empty(8, dtype=np.bool_)
        try:
            internal, limited, violated = post_kernel(u, d.jac, d.n, d.wrench, d.G, d.bl,
                                                      d.bu, residual, active)
        except TypeError:  # not a float64 vector
            violated = VIOLATION_NONFINITE
        if violated >= 0:
            return self._recover(d, t0, anchor, problem, STATUS_UNVERIFIED,
                                 self._violation(d, u, violated))
        if anchor:
            self.u_prev = u
        return AllocationResult(True, u, residual, internal, active, _clock() - t0, "optimal",
                                limited)

def _failed_indices(failed: Iterable[int | str], names: tuple[str, ...]) -> tuple[int, ...]:
    """Indices of the failed actuators, from indices or joint names; at most one.

    Raises:
        ParameterError: not a sequence of indices or names (e.g. a bare integer), an unknown
            name or index, or more than one failed actuator.
    """
    if failed is None or isinstance(failed, bytes | dict) or not isinstance(failed, Iterable):
        raise ParameterError(f"failed must be a sequence of actuator indices 0..{len(names) - 1}"
                             f" or names {names} (e.g. ('X',)), got {failed!r:.60}",
                             name="failed", value=failed)
    failed = tuple(failed)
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
