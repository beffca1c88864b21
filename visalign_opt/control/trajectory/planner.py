"""The CasADi planner: minimum-time or minimum-jerk rest-to-rest moves along the joint line.

The only module of the package that imports CasADi. The formulation is in the package
docstring; this module builds the LP/QP once (:meth:`TrajectoryPlanner._build`) and solves it
per move (:meth:`TrajectoryPlanner.plan`). Where each block sits in the decision vector and the
parameter vector is fixed once, in a :class:`_Layout`, and both the symbolic problem and the
numeric bounds, parameters and solution are read and written through it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..._validate import integer, positive, stroke_limit
from ...exceptions import ParameterError, TrajectoryInfeasible
from ...params import PlantParams
from ...pose import Pose2D
from ...stage import Stage
from ...stage.kinematics import as_stage
from .baselines import force_capacity, force_coefficients, min_time_1d, move_ends
from .laws import JerkLaw, QuinticLaw
from .limits import STILL, KinematicLimits, as_limits, check_dynamics, usable_force
from .trajectory import (
    Trajectory,
    check_duration,
    pose_terms,
    require_paper,
    stroke_interval,
    z_of_pose,
)

_OBJECTIVES = ("min_time", "min_jerk")
_OSQP_MAX_ITER = 100000  # OSQP iterations per QP solve (CasADi's OSQP has no time limit)
_QRQP_MAX_ITER = 1000  # qrqp iterations per QP solve


@dataclass(frozen=True)
class _Block:
    """One named block of a vector: a (rows, cols) matrix stored column-major."""

    name: str
    rows: int
    cols: int = 1


class _Layout:
    """Named slices of a vector made of blocks, in order (built once per planner).

    Args:
        blocks: the blocks, in their order in the vector.
    """

    def __init__(self, blocks: tuple[_Block, ...]) -> None:
        self.blocks = blocks
        self._slices: dict[str, slice] = {}
        offset = 0
        for b in blocks:
            self._slices[b.name] = slice(offset, offset + b.rows * b.cols)
            offset += b.rows * b.cols
        self.size = offset

    def __getitem__(self, name: str) -> slice:
        return self._slices[name]

    def index(self, name: str, k: int) -> int:
        """Position of entry ``k`` of block ``name`` (negative ``k`` counts from its end)."""
        sl = self._slices[name]
        return sl.start + k if k >= 0 else sl.stop + k

    def symbols(self) -> tuple[dict[str, ca.SX], ca.SX]:
        """One CasADi symbol per block (its shape) and the vector that stacks them."""
        syms = {b.name: ca.SX.sym(b.name, b.rows, b.cols) for b in self.blocks}
        return syms, ca.vertcat(*(ca.vec(syms[b.name]) for b in self.blocks))

    def pack(self, **values: Any) -> np.ndarray:
        """The numeric vector, shape (size,), from one value per block (matrices column-major)."""
        out = np.empty(self.size)
        for b in self.blocks:
            out[self._slices[b.name]] = np.asarray(values[b.name], dtype=float).ravel(order="F")
        return out


def _layouts(n: int, dynamics: bool) -> tuple[_Layout, _Layout]:
    """The decision vector x and the parameter vector p of an N-segment grid.

    x = [T, s (N+1), y1 (N+1), y2 (N+1), y3 (N), σ' (N+1 with dynamics, else 0)];
    p = [T_k, κ_v, κ_a, κ_j] and, with dynamics, [A (N+1, 4), B (N+1, 4), s'_ref (N+1), ū (4)].
    """
    x = _Layout((_Block("T", 1), _Block("s", n + 1), _Block("y1", n + 1), _Block("y2", n + 1),
                 _Block("y3", n), _Block("sigma", n + 1 if dynamics else 0)))
    p_blocks: tuple[_Block, ...] = (_Block("Tk", 1), _Block("kv", 1), _Block("ka", 1),
                                    _Block("kj", 1))
    if dynamics:
        p_blocks += (_Block("A", n + 1, 4), _Block("B", n + 1, 4), _Block("s1ref", n + 1),
                     _Block("ubar", 4))
    return x, _Layout(p_blocks)


class TrajectoryPlanner:
    """Plans rest-to-rest moves: minimum time, or minimum jerk at a fixed duration.

    The CasADi problem is built once here; :meth:`plan` only sets parameter values and solves
    (see the package docstring for the formulation). Within one plan each LP/QP of the Newton
    iteration on T starts from the previous one's solution; nothing carries over from one
    ``plan`` call to the next (planning is history-free).

    Args:
        stage: the paper-geometry stage (joint limits act on its U, V, W, X; stroke from it).
        limits: per-joint velocity, acceleration and jerk limits.
        dynamics: the nominal model for motor-force limits through the rigid model and for
            ``u_ff`` (None: kinematic limits only, ``u_ff`` zeros).
        objective: ``"min_time"`` or ``"min_jerk"`` (needs ``duration``).
        duration: the fixed move time for ``"min_jerk"`` [s] (``plan`` may override it).
        n_intervals: grid segments N (accuracy ~0.1 % of the bound at 40).
        solver: CasADi conic plugin for the LP/QP; default ``"highs"`` for the minimum-time LP
            and ``"osqp"`` for the minimum-jerk QP, on which HiGHS and qrqp stop early here
            (OSQP runs at tolerance 1e-6, polished, whenever it is chosen).
        solver_options: extra options for that plugin, merged into the defaults here (a
            plugin's own option dict, e.g. ``{"highs": {...}}``, key by key).
        tol: accepted relative loss of optimality from the tangents of T², T³ (stops the
            Newton iteration on T).
        max_iterations: most LP/QP solves per plan.
        time_limit: wall-time budget of one :meth:`plan` [s]. It is checked after every
            LP/QP solve, and each solve is bounded too: HiGHS's simplex terminates on its own
            (its ``time_limit`` counts over the solver's whole life, across plans, so it is
            not used); the CasADi OSQP interface has no clock, so OSQP is bounded by
            ``max_iter`` (100000, ~1 s on the minimum-jerk QP); qrqp by ``max_iter`` 1000;
            another plugin by whatever limit ``solver_options`` gives it. A plan therefore
            returns or raises within about ``time_limit`` plus one solve.
        stroke: the usable stroke a plan's goal must be within, ±[m]: give the controller's
            ``usable_stroke`` and a goal it would refuse at ``reset`` is refused here
            instead, by :class:`~visalign_opt.exceptions.StrokeInfeasible` (a
            TrajectoryInfeasible and a StrokeError); default the stage's stroke.

    Every plan is bounded: at most ``max_iterations`` solves, each with the limits above, and
    the ``time_limit`` budget; hitting any of them raises :class:`TrajectoryInfeasible`.
    """

    def __init__(self, stage: Stage, limits: KinematicLimits,
                 dynamics: PlantParams | None = None, *, objective: str = "min_time",
                 duration: float | None = None, n_intervals: int = 40, solver: str | None = None,
                 solver_options: dict[str, Any] | None = None, tol: float = 1e-6,
                 max_iterations: int = 30, time_limit: float = 10.0,
                 stroke: float | None = None) -> None:
        self.h = require_paper(as_stage(stage))
        as_limits(limits)
        if objective not in _OBJECTIVES:
            raise ParameterError(f"objective must be one of {_OBJECTIVES}, got {objective!r}",
                                 name="objective", value=objective)
        n_intervals = integer(n_intervals, "n_intervals", minimum=4, maximum=1000)
        dynamics = check_dynamics(dynamics)
        self.stage, self.limits, self.dynamics = stage, limits, dynamics
        self.objective, self.n = objective, n_intervals
        self.duration = None if duration is None else check_duration(duration)
        self.tol = positive(tol, "tol")
        self.max_iterations = integer(max_iterations, "max_iterations", minimum=1)
        self.time_limit = positive(time_limit, "time_limit")
        #: the usable stroke a goal must be within, ±[m]
        self.stroke = stroke_limit(stroke, stage)
        if dynamics is not None:  # fail early if friction leaves no force at all
            usable_force(dynamics, stage, limits.velocity)
        self._scale = (1.0, 1.0, 1.0) if objective == "min_time" else (
            float(n_intervals), float(n_intervals) ** 2, float(n_intervals) ** 3)
        t0 = time.perf_counter()
        self._build(solver, solver_options or {})
        self.build_time = time.perf_counter() - t0
        self._ratio = 1.0005  # typical T / T_estimate of the 40-segment grid: the first guess

    def _build(self, solver: str | None, solver_options: dict[str, Any]) -> None:
        n, dtau, inf = self.n, 1.0 / self.n, ca.inf
        dyn = self.dynamics is not None
        self._x_layout, self._p_layout = _layouts(n, dyn)

        # decision variables: T, s and y1, y2, y3 = (s', s'', jerk) / scale at the nodes, σ'.
        # The minimum-jerk QP uses the increments per grid step (scale n, n², n³), which keeps
        # its rows O(1): OSQP needs that; the minimum-time LP solves faster with HiGHS unscaled.
        xs, x = self._x_layout.symbols()
        T, s, sig = xs["T"], xs["s"], xs["sigma"]
        scale = self._scale
        s1, s2, jerk = xs["y1"] * scale[0], xs["y2"] * scale[1], xs["y3"] * scale[2]
        w1, w2, w3 = s1 / n, s2 / n**2, jerk / n**3  # increments per grid step
        # parameters: T_k, κ_v, κ_a, κ_j, then per node A (4), B (4), s'_ref, and ū (4)
        ps, p = self._p_layout.symbols()
        Tk, kv, ka, kj = ps["Tk"], ps["kv"], ps["ka"], ps["kj"]
        t2 = 2 * Tk * T - Tk**2  # tangent of T² at T_k: ≤ T²
        t3 = 3 * Tk**2 * T - 2 * Tk**3  # tangent of T³ at T_k: ≤ T³

        # objective
        if self.objective == "min_time":
            f = T
        else:
            f = ca.sumsqr(jerk) * dtau
        rows, lower, upper = [], [], []

        def add(expr: ca.SX, lo: float, hi: float) -> None:
            rows.append(expr)
            lower.append(np.full(expr.numel(), lo))
            upper.append(np.full(expr.numel(), hi))

        # dynamics of the grid: exact integration of constant jerk over dτ
        add(s[1:] - (s[:-1] + w1[:-1] + w2[:-1] / 2 + w3 / 6), 0, 0)
        add(w1[1:] - (w1[:-1] + w2[:-1] + w3 / 2), 0, 0)
        add(w2[1:] - (w2[:-1] + w3), 0, 0)
        # kinematic limits: velocity at nodes and mid-segments, acceleration, jerk
        # between samples half a segment apart the quadratic velocity can exceed them by at
        # most |jerk|·(dτ/2)²/8; the rows keep that margin, so the limit holds everywhere
        s1_mid = s1[:-1] + dtau / 2 * s2[:-1] + dtau**2 / 8 * jerk
        v_max = kv * T - kj * t3 * dtau**2 / 32
        for v in (s1[1:-1], s1_mid):
            add(v - v_max, -inf, 0)
            add(v + v_max, 0, inf)
        add(s2[1:-1] - ka * t2, -inf, 0)
        add(s2[1:-1] + ka * t2, 0, inf)
        add(jerk - kj * t3, -inf, 0)
        add(jerk + kj * t3, 0, inf)
        # motor forces: u T² = A s'' + B (2 s'_ref s' − s'_ref²) + σ' n, |u T²| ≤ ū T²
        if dyn:
            coeff_a, coeff_b, s1_ref, usable = ps["A"], ps["B"], ps["s1ref"], ps["ubar"]
            nvec = self.stage.internal_mode(Pose2D())
            for i in range(4):
                u = (coeff_a[:, i] * s2 + coeff_b[:, i] * (2 * s1_ref * s1 - s1_ref**2)
                     + nvec[i] * sig)
                add(u - usable[i] * t2, -inf, 0)
                add(u + usable[i] * t2, 0, inf)
        # boundary conditions (rest to rest) are variable bounds: see _bounds
        g = ca.vertcat(*rows)
        self._lbg, self._ubg = np.concatenate(lower), np.concatenate(upper)
        opts: dict[str, Any] = {"error_on_fail": False}
        if solver is None:
            solver = "highs" if self.objective == "min_time" else "osqp"
        if solver == "osqp":  # the CasADi OSQP interface takes no time limit
            opts["osqp"] = {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                            "max_iter": _OSQP_MAX_ITER, "polish": True}
        elif solver == "qrqp":
            opts.update(print_iter=False, print_header=False, print_info=False,
                        max_iter=_QRQP_MAX_ITER)
        elif solver == "highs":
            # no HiGHS ``time_limit``: its clock runs over the life of the solver object, so
            # after enough plans every solve would stop at once ("Time limit reached"); the
            # per-plan budget is checked here after every solve, and HiGHS's simplex on these
            # small LPs terminates by itself
            opts["highs"] = {"output_flag": False}
        for key, value in solver_options.items():  # merge the plugin's own option dict
            if isinstance(value, dict) and isinstance(opts.get(key), dict):
                opts[key] = {**opts[key], **value}
            else:
                opts[key] = value
        try:
            self._solver = ca.qpsol("trajectory_lp", solver, {"x": x, "p": p, "f": f, "g": g},
                                    opts)
        except RuntimeError as err:
            raise ParameterError(f"CasADi conic solver {solver!r} is not usable here: {err}",
                                 name="solver", value=solver) from err
        self.solver_name = solver

    def _bounds(self, lo_s: float, hi_s: float, T_fixed: float | None) -> tuple[np.ndarray, ...]:
        """Variable bounds (lbx, ubx): T, the stroke range of s and rest at both ends."""
        X = self._x_layout
        lbx, ubx = np.full(X.size, -np.inf), np.full(X.size, np.inf)
        lbx[X["T"]], ubx[X["T"]] = (1e-6, 1e3) if T_fixed is None else (T_fixed, T_fixed)
        lbx[X["s"]], ubx[X["s"]] = lo_s, hi_s
        # rest to rest: s(0) = 0, s(1) = 1, s' = s'' = 0 at both ends
        for name, node, val in (("s", 0, 0.0), ("s", -1, 1.0), ("y1", 0, 0.0), ("y1", -1, 0.0),
                                ("y2", 0, 0.0), ("y2", -1, 0.0)):
            idx = X.index(name, node)
            lbx[idx] = ubx[idx] = val
        return lbx, ubx

    def _unpack(self, x: np.ndarray) -> tuple[Any, ...]:
        """(T, s, s', s'', jerk, σ') from the decision vector (scaled-time units)."""
        X = self._x_layout
        k1, k2, k3 = self._scale
        return (float(x[X.index("T", 0)]), x[X["s"]].copy(), x[X["y1"]] * k1,
                x[X["y2"]] * k2, x[X["y3"]] * k3, x[X["sigma"]])

    def _params(self, Tk: float, kappa: list[float], usable: np.ndarray | None,
                dq: np.ndarray, z0: np.ndarray, dz: np.ndarray, s_nodes: np.ndarray,
                s1_nodes: np.ndarray) -> np.ndarray:
        """The parameter vector p; the force rows are linearised at (s_nodes, s1_nodes)."""
        values: dict[str, Any] = {"Tk": Tk, "kv": kappa[0], "ka": kappa[1], "kj": kappa[2]}
        if self.dynamics is not None:
            z = z0 + np.outer(s_nodes, dz)
            pose, _, _ = pose_terms(z, z, z, self.h)
            coeff_a, coeff_b = force_coefficients(self.stage, self.dynamics, dq, pose, dz)
            values.update(A=coeff_a, B=coeff_b, s1ref=s1_nodes, ubar=usable)
        return self._p_layout.pack(**values)

    def _force_excess(self, x: np.ndarray, dq: np.ndarray, z0: np.ndarray, dz: np.ndarray,
                      usable: np.ndarray) -> float:
        """Largest relative excess of the exact force rows at solution ``x`` over ū T²."""
        assert self.dynamics is not None  # called only with force rows (usable set)
        T, s, s1, s2, _, sig = self._unpack(x)
        z = z0 + np.outer(s, dz)
        pose, _, _ = pose_terms(z, z, z, self.h)
        coeff_a, coeff_b = force_coefficients(self.stage, self.dynamics, dq, pose, dz)
        u = coeff_a * s2[:, None] + coeff_b * (s1**2)[:, None] + np.outer(
            sig, self.stage.internal_mode(Pose2D()))
        scale = self.dynamics.force_limit * T**2
        return float(np.max(np.abs(u) - usable * T**2) / scale)

    def plan(self, p0: Pose2D, p1: Pose2D, *, duration: float | None = None) -> Trajectory:
        """Plan the move p0 → p1 (rest to rest).

        Args:
            p0: start pose (x, y [m], phi [rad]).
            p1: goal pose (x, y [m], phi [rad]).
            duration: fixed duration for ``"min_jerk"`` [s] (default: the constructor's);
                checked for every objective, ignored by ``"min_time"``.

        Raises:
            ParameterError: ``duration`` given and not a finite number in (0, 3600] s, or
                missing for ``"min_jerk"``; an end that is not a :class:`Pose2D`.
            TrajectoryInfeasible: the ends are beyond the stroke, the limits cannot be met in
                the fixed duration, the solver failed, or the plan hit ``max_iterations`` or
                ``time_limit``; ``diagnostics`` has ``reason`` (``"solver_failed"``,
                ``"iteration_limit"`` (of one solve), ``"time_limit"`` or
                ``"not_converged"`` (``max_iterations`` solves)), the solver's statuses, the
                iteration count, the elapsed time and the last T_k.
        """
        t_start = time.perf_counter()
        if duration is not None:
            duration = check_duration(duration)
        q0, q1 = move_ends(self.stage, p0, p1, self.stroke)
        dq = q1 - q0
        if not np.any(np.abs(dq) > 0):
            return Trajectory(self.stage, p0, p1, q0, q1, QuinticLaw(0.0), self.dynamics,
                              self.objective, {"iterations": 0})
        T_fixed = None
        if self.objective == "min_jerk":
            T_fixed = duration if duration is not None else self.duration
            if T_fixed is None:
                raise ParameterError("min_jerk needs a duration", name="duration")
            T_fixed = check_duration(T_fixed)
        d = np.abs(dq)
        with np.errstate(divide="ignore"):
            kappa = [float(np.min(row / d)) for row in self.limits.as_matrix()]
        lo_s, hi_s = stroke_interval(q0, dq, self.stage.stroke)
        lbx, ubx = self._bounds(lo_s, hi_s, T_fixed)
        z0 = z_of_pose(p0, self.h)
        dz = z_of_pose(p1, self.h) - z0
        # first guess: the exact 1-D bound of the line (with the motors' acceleration capacity)
        acc, usable = kappa[1], None
        if self.dynamics is not None:
            usable = usable_force(self.dynamics, self.stage, self.limits.velocity, d > STILL)
            acc = min(acc, force_capacity(self.stage, self.dynamics, usable, q0, q1, p0, p1))
        T_estimate = min_time_1d(1.0, kappa[0], acc, kappa[2])
        Tk = T_fixed if T_fixed is not None else T_estimate * self._ratio
        # where the force rows are first linearised: the quintic's s(τ) and s'(τ)
        tau = np.linspace(0.0, 1.0, self.n + 1)
        s_nodes = tau**3 * (10 + tau * (-15 + 6 * tau))
        s1_nodes = 30 * tau**2 * (1 - tau) ** 2
        # the first solve of every plan starts cold (planning is history-free); each later one
        # starts from the previous iterate's primal and dual solution
        start: dict[str, np.ndarray] = {}
        status: list[str] = []
        for it in range(1, self.max_iterations + 1):
            p = self._params(Tk, kappa, usable, dq, z0, dz, s_nodes, s1_nodes)
            sol = self._solver(p=p, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg, **start)
            stats = self._solver.stats()
            status.append(str(stats.get("return_status", "")))
            elapsed = time.perf_counter() - t_start
            out_of_time = elapsed > self.time_limit or "time limit" in status[-1].lower()
            if not stats.get("success", False) or out_of_time:
                reason = ("time_limit" if out_of_time else "iteration_limit"
                          if "iter" in status[-1].lower() else "solver_failed")
                what = (f"exceeded its time limit of {self.time_limit:.6g} s"
                        if out_of_time else "failed")
                raise TrajectoryInfeasible(
                    f"{self.objective} plan {what}: solver {self.solver_name} returned "
                    f"{status[-1]!r} (iteration {it}, {elapsed:.3g} s, T_k = {Tk:.6g} s)",
                    diagnostics={"reason": reason, "stats": stats, "iterations": it,
                                 "T_k": Tk, "statuses": status, "elapsed_s": elapsed,
                                 "time_limit_s": self.time_limit})
            x = np.asarray(sol["x"]).ravel()
            start = {"x0": x, "lam_x0": np.asarray(sol["lam_x"]).ravel(),
                     "lam_g0": np.asarray(sol["lam_g"]).ravel()}
            T_new = float(x[self._x_layout.index("T", 0)])
            # the tangents' loss of optimality is about ((T − T_k)/T)²/2
            done = 0.5 * ((T_new - Tk) / T_new) ** 2 <= self.tol
            if done and usable is not None:  # force rows re-evaluated at the new solution
                done = self._force_excess(x, dq, z0, dz, usable) <= 1e-4  # 0.02 N at 200 N
            _, s_nodes, s1_nodes, _, _, _ = self._unpack(x)
            Tk = T_new
            if done:
                break
        else:
            raise TrajectoryInfeasible(
                f"{self.objective} plan did not converge in {self.max_iterations} iterations",
                diagnostics={"reason": "not_converged", "statuses": status, "T_k": Tk,
                             "iterations": self.max_iterations,
                             "elapsed_s": time.perf_counter() - t_start,
                             "time_limit_s": self.time_limit})
        _, s_nodes, s1_nodes, s2_nodes, jerk, _ = self._unpack(x)
        law = JerkLaw(Tk if T_fixed is None else T_fixed,
                      np.column_stack([s_nodes, s1_nodes, s2_nodes]), jerk)
        info = {"iterations": it, "solve_time_s": time.perf_counter() - t_start,
                "solver": self.solver_name, "statuses": status, "estimate": T_estimate}
        return Trajectory(self.stage, p0, p1, q0, q1, law, self.dynamics, self.objective, info)


__all__ = ["TrajectoryPlanner"]
