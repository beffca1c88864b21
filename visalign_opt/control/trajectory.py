"""Rest-to-rest platform moves: a CasADi planner (minimum time, minimum jerk) and baselines.

Where the moves live. For the paper's square stage the joints are linear in
z = (x, y, c) with c(φ) = h(cos φ + sin φ − 1)/2:  q = M z,  M rows (1,0,1), (0,1,1),
(−1,0,1), (0,−1,1). Every move here follows the straight line in joint space,
q(t) = q0 + s(t)(q1 − q0), with one scalar time law s: [0, T] → [0, 1]. Both ends satisfy the
closure U + W = V + X and the closure is linear in q, so it holds on the whole move by
construction (the rounding of one multiply-add, ~1e-19 m). The pose follows from z by the exact
inverse of c(φ). With purely kinematic limits that are equal for all joints (the default) the
straight line is also time-optimal: its limiting joint is the one with the largest |Δqᵢ|, and no
path can move that joint faster than its own one-dimensional bound (the ruckig
phase-synchronised duration). With unequal per-joint limits, different joints may bind
velocity, acceleration and jerk; the line is then optimal only among straight-line moves
(ruckig falls back to time synchronisation there, which breaks the closure by up to ~0.1 mm).

The planner (:class:`TrajectoryPlanner`) discretises s on a fixed grid of ``n_intervals`` equal
segments of normalised time τ = t/T with piecewise-constant jerk, in scaled variables
s' = T ṡ, s'' = T² s̈, s''' = T³ s⃛, so that the dynamics of the grid do not depend on T.
The limits then read |s'| ≤ κ_v T, |s''| ≤ κ_a T², |s'''| ≤ κ_j T³ and, with a dynamic model,
|uᵢ| T² ≤ ūᵢ T². T² and T³ are replaced by their tangents at a guess T_k, which lie below them
(T³ − 3T_k²T + 2T_k³ = (T − T_k)²(T + 2T_k) ≥ 0), so every iterate is feasible for the true
limits. The resulting LP (minimum time) or QP (minimum jerk at fixed T) is a CasADi ``qpsol``
built once with parameters for the move, the limits and T_k; ``plan`` updates T_k until it is
stationary (a Newton iteration on T), each solve given the previous iterate as initial guess.
The first T_k is the exact 1-D bound of the line times a fixed grid ratio, so one or two LPs
suffice (the loss from the tangents is ≈ ((T − T_k)/T)²/2). Nothing carries over from one
``plan`` call to the next: the same move always gives the same trajectory, whatever was
planned before (a closed-loop run must not depend on the runs before it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from .._validate import as_array, positive
from ..exceptions import ParameterError, StrokeError, TrajectoryInfeasible
from ..pose import Pose2D
from ..params import PlantParams
from ..stage import Stage
from .reference import TrajectorySample

#: q = M z with z = (x, y, c), the paper stage's joints in generalised coordinates.
JOINT_MAP = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [-1.0, 0.0, 1.0], [0.0, -1.0, 1.0]])

#: a joint whose move is shorter than this [m] (below any encoder count) counts as still
_STILL = 1e-9

# peaks of the quintic σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its derivatives on [0, 1]
_QUINTIC_PEAKS = (15.0 / 8.0, 10.0 / math.sqrt(3.0), 60.0)


# -- limits and dynamics ------------------------------------------------------------------------
def _per_joint(value: Any, name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (4,)) if np.ndim(value) == 0 else (
        as_array(value, name, (4,)))
    for v in arr:
        positive(v, name)
    return np.array(arr, dtype=float)


@dataclass(frozen=True)
class KinematicLimits:
    """Per-joint limits for planning (DESIGN §5 defaults: 50 mm/s, 2 m/s², 100 m/s³).

    Attributes:
        velocity: |q̇ᵢ| limit [m/s], scalar or shape (4,).
        acceleration: |q̈ᵢ| limit [m/s²], scalar or shape (4,).
        jerk: |q⃛ᵢ| limit [m/s³], scalar or shape (4,).
    """

    velocity: Any = 0.05
    acceleration: Any = 2.0
    jerk: Any = 100.0

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration", "jerk"):
            object.__setattr__(self, name, _per_joint(getattr(self, name), name))

    def as_matrix(self) -> np.ndarray:
        """Rows velocity, acceleration, jerk; one column per joint (U, V, W, X): shape (3, 4)."""
        return np.vstack([self.velocity, self.acceleration, self.jerk])


_DEFAULT_PLANT = PlantParams()


@dataclass(frozen=True)
class DynamicLimits:
    """The rigid nominal model used for motor-force limits and the feed-forward ``u_ff``.

    Model: platform M_p p̈ = Jᵀ f; carriage uᵢ = mᵢ q̈ᵢ + F_fric,i(q̇ᵢ) + fᵢ, with an unpowered
    axis held at uᵢ = 0 (its carriage is dragged by the platform). In planning, friction is a
    bounded disturbance: each powered motor keeps a reserve for its own friction and for the
    share of the passive carriages' friction it has to overcome.

    Attributes:
        platform_mass: platform + mask [kg].
        platform_inertia: I_z [kg·m²].
        carriage_mass: per-axis moving mass [kg].
        force_limit: |uᵢ| limit per powered motor [N].
        friction_coulomb: kinetic friction per axis [N] (feed-forward).
        friction_static: breakaway friction per axis [N] (planning reserve).
        friction_viscous: viscous friction [N·s/m].
        stribeck_velocity: velocity scale of the smoothed sign in the feed-forward [m/s].
        powered: which of (U, V, W, X) have a powered motor.
    """

    # defaults: the default plant's (one source for the nominal model's numbers)
    platform_mass: float = _DEFAULT_PLANT.platform_mass
    platform_inertia: float = _DEFAULT_PLANT.inertia
    carriage_mass: float = _DEFAULT_PLANT.carriage_mass
    force_limit: float = _DEFAULT_PLANT.force_limit
    friction_coulomb: float = _DEFAULT_PLANT.friction_coulomb
    friction_static: float = _DEFAULT_PLANT.friction_static
    friction_viscous: float = _DEFAULT_PLANT.friction_viscous
    stribeck_velocity: float = _DEFAULT_PLANT.stribeck_velocity
    powered: tuple[bool, bool, bool, bool] = _DEFAULT_PLANT.powered

    def __post_init__(self) -> None:
        for name in ("platform_mass", "platform_inertia", "carriage_mass", "force_limit",
                     "stribeck_velocity"):
            positive(getattr(self, name), name)
        for name in ("friction_coulomb", "friction_static", "friction_viscous"):
            positive(getattr(self, name), name, allow_zero=True)
        powered = tuple(bool(p) for p in self.powered)
        if len(powered) != 4 or sum(powered) < 3:
            raise ParameterError("powered must have 4 entries (U, V, W, X), at least 3 True",
                                 name="powered", value=self.powered)
        object.__setattr__(self, "powered", powered)

    @classmethod
    def from_params(cls, params: Any) -> DynamicLimits:
        """Take masses, friction, force limit and powered axes from a ``sim.PlantParams``."""
        return cls(platform_mass=params.platform_mass, platform_inertia=params.inertia,
                   carriage_mass=params.carriage_mass, force_limit=params.force_limit,
                   friction_coulomb=params.friction_coulomb,
                   friction_static=params.friction_static,
                   friction_viscous=params.friction_viscous,
                   stribeck_velocity=params.stribeck_velocity, powered=tuple(params.powered))

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """Nominal friction force [N] at joint velocities ``qd`` [m/s] (smoothed Coulomb)."""
        return (self.friction_coulomb * np.tanh(qd / self.stribeck_velocity)
                + self.friction_viscous * qd)

    def usable_force(self, stage: Stage, velocity: np.ndarray,
                     moving: np.ndarray | None = None) -> np.ndarray:
        """Force bound left for motion per axis [N], shape (4,); 0 for unpowered axes.

        Each moving axis's friction is bounded by F_static + b·vᵢ (vᵢ its velocity limit); a
        carriage that does not move needs none. A passive axis k's friction reaches the powered
        motors through the limb forces, g = (J_pᵀ)⁻¹ J_kᵀ at home.

        Args:
            stage: the stage (its Jacobian at home).
            velocity: per-joint velocity limits [m/s], shape (4,).
            moving: which joints move (default all), shape (4,).
        """
        moving = np.ones(4, dtype=bool) if moving is None else np.asarray(moving, dtype=bool)
        worst = np.where(moving, self.friction_static + self.friction_viscous
                         * np.asarray(velocity), 0.0)
        powered = np.array(self.powered)
        reserve = np.where(powered, worst, 0.0)
        jac = stage.jacobian(Pose2D())
        for k in np.flatnonzero(~powered):
            g = np.linalg.solve(jac[powered].T, jac[k])
            reserve[powered] += np.abs(g) * worst[k]
        usable = np.where(powered, self.force_limit - reserve, 0.0)
        if np.any(usable[powered] <= 0):
            raise TrajectoryInfeasible(
                f"friction reserve {reserve.max():.3g} N leaves no force within the "
                f"{self.force_limit:g} N limit", diagnostics={"reserve_N": reserve.tolist()})
        return usable


# -- geometry of the straight joint-space line --------------------------------------------------
def _require_paper(stage: Stage) -> float:
    if stage.paper_h is None or stage.n_limbs != 4:
        raise ParameterError("trajectory planning needs the paper's square 4PPR geometry "
                             "(a Stage from paper_stage())", name="stage")
    return float(stage.paper_h)


def _z_of_pose(pose: Pose2D, h: float) -> np.ndarray:
    return np.array([pose.x, pose.y, 0.5 * h * (math.cos(pose.phi) + math.sin(pose.phi) - 1.0)])


def _pose_terms(z: np.ndarray, zd: np.ndarray, zdd: np.ndarray, h: float) -> tuple[np.ndarray, ...]:
    """Pose, velocity and acceleration (each (K, 3)) from z and its derivatives (K, 3)."""
    phi = np.arcsin((1.0 + 2.0 * z[:, 2] / h) / math.sqrt(2.0)) - math.pi / 4.0
    a = 0.5 * h * (np.cos(phi) - np.sin(phi))  # dc/dφ
    phid = zd[:, 2] / a
    phidd = (zdd[:, 2] + 0.5 * h * (np.sin(phi) + np.cos(phi)) * phid**2) / a
    pose = np.column_stack([z[:, 0], z[:, 1], phi])
    vel = np.column_stack([zd[:, 0], zd[:, 1], phid])
    acc = np.column_stack([zdd[:, 0], zdd[:, 1], phidd])
    return pose, vel, acc


def _stroke_interval(q0: np.ndarray, dq: np.ndarray, stroke: float) -> tuple[float, float]:
    """Range of s for which q0 + s dq stays within ±stroke (contains [0, 1])."""
    lo, hi = -np.inf, np.inf
    for a, b in zip(q0, dq, strict=True):
        if abs(b) > 0:
            e1, e2 = sorted(((-stroke - a) / b, (stroke - a) / b))
            lo, hi = max(lo, e1), min(hi, e2)
    return lo, hi


# -- time laws ----------------------------------------------------------------------------------
class _QuinticLaw:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ over ``duration`` [s]."""

    def __init__(self, duration: float) -> None:
        self.duration = duration

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """(s, ṡ, s̈, s⃛) at times t, shape (4, K); a zero duration is a step at t = 0."""
        T = self.duration
        if T == 0:
            return np.vstack([(t >= 0).astype(float), np.zeros((3, t.size))])
        tau = np.clip(t / T, 0.0, 1.0)
        inside = (t > 0) & (t < T)
        s = tau**3 * (10 + tau * (-15 + 6 * tau))
        sd = 30 * tau**2 * (1 - tau) ** 2 / T
        sdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        sddd = np.where(inside, 60 * (1 - 6 * tau + 6 * tau**2), 0.0) / T**3
        return np.vstack([s, sd, sdd, sddd])

    def evaluate_at(self, t: float) -> tuple[float, float, float, float]:
        """(s, ṡ, s̈, s⃛) at one time ``t`` [s] (the scalar form of :meth:`evaluate`)."""
        T = self.duration
        if T == 0:
            return (1.0 if t >= 0 else 0.0), 0.0, 0.0, 0.0
        tau = min(max(t / T, 0.0), 1.0)
        s = tau**3 * (10 + tau * (-15 + 6 * tau))
        sd = 30 * tau**2 * (1 - tau) ** 2 / T
        sdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        sddd = 60 * (1 - 6 * tau + 6 * tau**2) / T**3 if 0 < t < T else 0.0
        return s, sd, sdd, sddd


class _JerkLaw:
    """Piecewise-constant jerk on N equal segments; nodes in scaled variables (s, s', s'')."""

    def __init__(self, duration: float, nodes: np.ndarray, jerk: np.ndarray) -> None:
        self.duration = duration
        self.nodes = nodes  # (N + 1, 3)
        self.jerk = jerk  # (N,)

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """(s, ṡ, s̈, s⃛) at times t, shape (4, K); exactly (0, 0, 0, 0) / (1, 0, 0, 0) outside."""
        T, n = self.duration, self.jerk.size
        tau = np.clip(t / T, 0.0, 1.0)
        k = np.minimum((tau * n).astype(int), n - 1)
        dt = tau - k / n
        s0, s1, s2 = self.nodes[k].T
        j = self.jerk[k]
        out = np.vstack([s0 + dt * (s1 + dt * (s2 / 2 + dt * j / 6)),
                         (s1 + dt * (s2 + dt * j / 2)) / T,
                         (s2 + dt * j) / T**2,
                         j / T**3])
        out[:, t <= 0] = 0.0
        end = t >= T
        out[:, end] = 0.0
        out[0, end] = 1.0
        return out

    def evaluate_at(self, t: float) -> tuple[float, float, float, float]:
        """(s, ṡ, s̈, s⃛) at one time ``t`` [s] (the scalar form of :meth:`evaluate`)."""
        T, n = self.duration, self.jerk.size
        if t <= 0:
            return 0.0, 0.0, 0.0, 0.0
        if t >= T:
            return 1.0, 0.0, 0.0, 0.0
        tau = t / T
        k = min(int(tau * n), n - 1)
        dt = tau - k / n
        s0, s1, s2 = (float(v) for v in self.nodes[k])
        j = float(self.jerk[k])
        return (s0 + dt * (s1 + dt * (s2 / 2 + dt * j / 6)), (s1 + dt * (s2 + dt * j / 2)) / T,
                (s2 + dt * j) / T**2, j / T**3)


# -- the trajectory -----------------------------------------------------------------------------
@dataclass(frozen=True)
class TrajectoryArrays:
    """A trajectory sampled at K instants (see :meth:`Trajectory.sample_many`).

    Attributes:
        t: times [s], (K,).  pose, velocity, acceleration: (K, 3) [m, rad and derivatives].
        q, qd, qdd, qddd: joints and their derivatives [m, m/s, m/s², m/s³], (K, 4).
        u_ff: nominal motor forces [N], (K, 4); zeros without a dynamic model.
    """

    t: np.ndarray
    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    u_ff: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A rest-to-rest move along the straight joint-space line q0 → q1 (implements Reference).

    Attributes:
        stage: the (paper-geometry) stage the move was planned for.
        start, goal: end poses.
        q0, q1: end joint vectors [m], shape (4,).
        law: the scalar time law s(t).
        dynamics: the nominal model for ``u_ff`` (None: zeros).
        method: how it was made (``"min_time"``, ``"min_jerk"``, ``"quintic"``, ...).
        stats: planner diagnostics (iterations, solve time, solver status).
    """

    stage: Stage
    start: Pose2D
    goal: Pose2D
    q0: np.ndarray
    q1: np.ndarray
    law: Any
    dynamics: DynamicLimits | None = None
    method: str = ""
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Time after which the trajectory rests at ``goal`` [s]."""
        return float(self.law.duration)

    def sample(self, t: float) -> TrajectorySample:
        """The reference at time ``t`` [s]; the start before 0, the goal after ``duration``.

        Without dynamics this is a scalar fast path (a few µs, once per control period);
        it equals ``sample_many([t])``.
        """
        t = float(t)
        if self.dynamics is not None:
            arr = self.sample_many(np.array([t]))
            return TrajectorySample(t, Pose2D(*arr.pose[0]), arr.velocity[0],
                                    arr.acceleration[0], arr.q[0], arr.qd[0], arr.qdd[0],
                                    arr.u_ff[0])
        s, sd, sdd, _ = self.law.evaluate_at(t)
        dq = self._line[0]
        if t >= self.duration:
            return TrajectorySample(t, self.goal, np.zeros(3), np.zeros(3), self.q1.copy(),
                                    np.zeros(4), np.zeros(4), np.zeros(4))
        if t <= 0:
            return TrajectorySample(t, self.start, np.zeros(3), np.zeros(3), self.q0.copy(),
                                    np.zeros(4), np.zeros(4), np.zeros(4))
        h = float(self.stage.paper_h)  # type: ignore[arg-type]
        z0, dz = self._line[1], self._line[2]
        c = z0[2] + s * dz[2]
        phi = math.asin((1.0 + 2.0 * c / h) / math.sqrt(2.0)) - math.pi / 4.0
        a = 0.5 * h * (math.cos(phi) - math.sin(phi))  # dc/dφ
        phid = sd * dz[2] / a
        phidd = (sdd * dz[2] + 0.5 * h * (math.sin(phi) + math.cos(phi)) * phid**2) / a
        pose = Pose2D(z0[0] + s * dz[0], z0[1] + s * dz[1], phi)
        vel = np.array((sd * dz[0], sd * dz[1], phid))
        acc = np.array((sdd * dz[0], sdd * dz[1], phidd))
        return TrajectorySample(t, pose, vel, acc, self.q0 + s * dq, sd * dq, sdd * dq,
                                np.zeros(4))

    @cached_property
    def _line(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q1 − q0, z(start), z(goal) − z(start)) of the straight line, cached."""
        h = float(self.stage.paper_h)  # type: ignore[arg-type]
        z0 = _z_of_pose(self.start, h)
        return self.q1 - self.q0, z0, _z_of_pose(self.goal, h) - z0

    def sample_many(self, t: object) -> TrajectoryArrays:
        """The trajectory at the times ``t`` [s], shape (K,) (vectorised :meth:`sample`)."""
        ts = as_array(t, "t", (None,))
        s = self.law.evaluate(ts)  # (4, K)
        dq = self.q1 - self.q0
        q = self.q0 + np.outer(s[0], dq)
        q[ts >= self.duration] = self.q1
        qd, qdd, qddd = (np.outer(s[i], dq) for i in (1, 2, 3))
        h = float(self.stage.paper_h)  # type: ignore[arg-type]
        z0 = _z_of_pose(self.start, h)
        dz = _z_of_pose(self.goal, h) - z0
        z = z0 + np.outer(s[0], dz)
        z[ts >= self.duration] = z0 + dz
        pose, vel, acc = _pose_terms(z, np.outer(s[1], dz), np.outer(s[2], dz), h)
        pose[ts <= 0] = self.start.as_array()
        pose[ts >= self.duration] = self.goal.as_array()
        u_ff = (np.zeros_like(q) if self.dynamics is None else
                _feedforward(self.stage, self.dynamics, pose, acc, qd, qdd))
        return TrajectoryArrays(ts, pose, vel, acc, q, qd, qdd, qddd, u_ff)

    def with_feedforward(self, dynamics: DynamicLimits | None) -> Trajectory:
        """The same move with ``u_ff`` computed from ``dynamics`` (limits are not re-checked)."""
        return replace(self, dynamics=dynamics)

    def closure_drift(self, n_samples: int = 1001) -> float:
        """Largest |U + W − V − X| over ``n_samples`` instants [m]."""
        q = self.sample_many(np.linspace(0.0, self.duration, n_samples)).q
        return float(np.max(np.abs(q[:, 0] + q[:, 2] - q[:, 1] - q[:, 3])))


def _feedforward(stage: Stage, dyn: DynamicLimits, pose: np.ndarray, acc: np.ndarray,
                 qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Nominal motor forces [N], (K, 4): carriage inertia + friction + limb forces.

    4 powered axes: the internal force is chosen as close to 0 as the usable force allows;
    an unpowered axis has u = 0 and its limb force follows from its carriage.
    """
    powered = np.array(dyn.powered)
    carriage = dyn.carriage_mass * qdd + dyn.friction(qd)  # (K, 4)
    wrench = acc * np.array([dyn.platform_mass, dyn.platform_mass, dyn.platform_inertia])
    jac = stage.jacobian(pose)  # (K, 4, 3)
    out = np.zeros_like(carriage)
    if powered.all():
        f = np.einsum("kij,kj->ki", jac, np.linalg.solve(
            np.einsum("kij,kil->kjl", jac, jac), wrench[..., None])[..., 0])  # J⁺ᵀ w
        base = carriage + f
        n = stage.internal_mode(Pose2D())  # (4,): pose-independent on the paper stage
        limit = dyn.force_limit
        lo = np.max(np.where(n > 0, (-limit - base) / n, (limit - base) / n), axis=1)
        hi = np.min(np.where(n > 0, (limit - base) / n, (-limit - base) / n), axis=1)
        sigma = np.clip(0.0, lo, np.maximum(lo, hi))
        return base + sigma[:, None] * n
    (k,) = np.flatnonzero(~powered)
    f_k = -carriage[:, k]
    rhs = wrench - jac[:, k, :] * f_k[:, None]
    f_p = np.linalg.solve(np.transpose(jac[:, powered, :], (0, 2, 1)), rhs[..., None])[..., 0]
    out[:, powered] = carriage[:, powered] + f_p
    return out


# -- baselines ----------------------------------------------------------------------------------
def _ends(stage: Stage, p0: Pose2D, p1: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    _require_paper(stage)
    for name, p in (("p0", p0), ("p1", p1)):
        if not isinstance(p, Pose2D):
            raise ParameterError(f"{name} must be a Pose2D, got {type(p).__name__}", name=name)
    try:
        return stage.inverse(p0), stage.inverse(p1)
    except StrokeError as err:
        raise TrajectoryInfeasible(f"move end is beyond the stroke: {err}",
                                   diagnostics={"joints": err.joints, "q": err.q}) from err


def quintic_trajectory(stage: Stage, p0: Pose2D, p1: Pose2D, duration: float = 0.6, *,
                       dynamics: DynamicLimits | None = None) -> Trajectory:
    """The paper's reference: a rest-to-rest quintic of ``duration`` [s] (rise time 0.6 s).

    The quintic is applied in joint space with one common profile,
    q(t) = q0 + σ(t/T)(q1 − q0), which keeps U + W = V + X (per-joint profiles of different
    durations would not).
    """
    q0, q1 = _ends(stage, p0, p1)
    return Trajectory(stage, p0, p1, q0, q1, _QuinticLaw(positive(duration, "duration")),
                      dynamics, "quintic")


def _force_capacity(stage: Stage, dyn: DynamicLimits, usable: np.ndarray, q0: np.ndarray,
                    q1: np.ndarray, p0: Pose2D, p1: Pose2D) -> float:
    """Largest |s̈| [1/s²] the motors allow along the line (ṡ² terms neglected), both ends."""
    h = float(stage.paper_h)  # type: ignore[arg-type]
    best = np.inf
    for pose in (p0, p1):
        coeff, _ = _force_coefficients(stage, dyn, q1 - q0, np.array([pose.as_array()]),
                                       _z_of_pose(p1, h) - _z_of_pose(p0, h))
        n = stage.internal_mode(pose)
        best = min(best, _max_scale(coeff[0], n, usable, np.array(dyn.powered)))
    return best


def _max_scale(a: np.ndarray, n: np.ndarray, usable: np.ndarray, powered: np.ndarray) -> float:
    """Largest λ such that some σ gives |λ aᵢ + σ nᵢ| ≤ usableᵢ (= 0 where unpowered)."""
    if not powered.all():  # σ fixed by the unpowered row: λ a_k + σ n_k = 0
        (k,) = np.flatnonzero(~powered)
        eff = np.abs(a - n * a[k] / n[k])[powered]
        return float(np.min(usable[powered] / np.maximum(eff, 1e-300)))

    def feasible(lam: float) -> bool:
        lo = np.where(n > 0, (-usable - lam * a) / n, (usable - lam * a) / n)
        hi = np.where(n > 0, (usable - lam * a) / n, (-usable - lam * a) / n)
        return bool(np.max(lo) <= np.min(hi))

    hi = 1.0
    while feasible(hi):
        hi *= 2.0
        if hi > 1e15:
            return np.inf
    lo = 0.0
    while hi - lo > 1e-12 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return lo


def fastest_quintic(stage: Stage, p0: Pose2D, p1: Pose2D, limits: KinematicLimits, *,
                    dynamics: DynamicLimits | None = None) -> Trajectory:
    """The shortest joint-space quintic (as :func:`quintic_trajectory`) within ``limits``.

    Its duration is the largest of 15/8·D/v, √(10/√3·D/a), ∛(60·D/j) over the joints (D = |Δqᵢ|)
    and, with ``dynamics``, √(10/√3 / s̈_max) for the motor-force capacity s̈_max at the ends.
    """
    q0, q1 = _ends(stage, p0, p1)
    T = _quintic_duration(q1 - q0, limits)
    if dynamics is not None and T > 0:
        usable = dynamics.usable_force(stage, limits.velocity, np.abs(q1 - q0) > _STILL)
        cap = _force_capacity(stage, dynamics, usable, q0, q1, p0, p1)
        T = max(T, math.sqrt(_QUINTIC_PEAKS[1] / cap))
    return Trajectory(stage, p0, p1, q0, q1, _QuinticLaw(T), dynamics, "fastest_quintic")


def _quintic_duration(dq: np.ndarray, limits: KinematicLimits) -> float:
    d = np.abs(dq)
    v, a, j = limits.as_matrix()
    return float(max(np.max(_QUINTIC_PEAKS[0] * d / v), np.max(np.sqrt(_QUINTIC_PEAKS[1] * d / a)),
                     np.max(np.cbrt(_QUINTIC_PEAKS[2] * d / j))))


def _force_coefficients(stage: Stage, dyn: DynamicLimits, dq: np.ndarray, pose: np.ndarray,
                        dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-node A, B (K, 4) with u·T² = A s'' + B s'² + σ' n (friction in the reserve)."""
    h = float(stage.paper_h)  # type: ignore[arg-type]
    phi = pose[:, 2]
    a = 0.5 * h * (np.cos(phi) - np.sin(phi))
    g = np.column_stack([np.full_like(phi, dz[0]), np.full_like(phi, dz[1]), dz[2] / a])
    e = np.column_stack([np.zeros_like(phi), np.zeros_like(phi),
                         0.5 * h * (np.sin(phi) + np.cos(phi)) * dz[2] ** 2 / a**3])
    mp = np.array([dyn.platform_mass, dyn.platform_mass, dyn.platform_inertia])
    jac = stage.jacobian(pose)  # (K, 4, 3)
    jpt = np.einsum("kij,kjl->kil", jac, np.linalg.inv(np.einsum("kij,kil->kjl", jac, jac)))
    coeff_a = dyn.carriage_mass * dq + np.einsum("kij,kj->ki", jpt, mp * g)
    coeff_b = np.einsum("kij,kj->ki", jpt, mp * e)
    return coeff_a, coeff_b


def min_time_1d(distance: float, velocity: float, acceleration: float, jerk: float) -> float:
    """Exact minimum time [s] of a rest-to-rest 1-D move under |v|, |a|, |j| limits.

    The classic 7-phase jerk-limited profile (some phases of zero length): a cruise phase if
    ``distance`` allows reaching ``velocity``, a constant-acceleration phase if the peak
    velocity exceeds a²/j.
    """
    d, v, a, j = abs(distance), velocity, acceleration, jerk
    if d == 0:
        return 0.0
    if v * j >= a * a:  # the acceleration limit is reached on the way to v
        reach = v * (v / a + a / j)
        if d >= reach:
            return d / v + v / a + a / j
        vp = 0.5 * a * (-a / j + math.sqrt((a / j) ** 2 + 4.0 * d / a))
        if vp >= a * a / j:
            return 2.0 * (vp / a + a / j)
    else:
        reach = 2.0 * v * math.sqrt(v / j)
        if d >= reach:
            return d / v + 2.0 * math.sqrt(v / j)
    vp = (d * d * j / 4.0) ** (1.0 / 3.0)
    return 4.0 * math.sqrt(vp / j)


def kinematic_bound(stage: Stage, p0: Pose2D, p1: Pose2D, limits: KinematicLimits) -> float:
    """A lower bound on the duration of any rest-to-rest move p0 → p1 under per-joint limits [s].

    Each joint alone needs at least its 1-D time, so the largest of them bounds every path.
    With limits equal for all joints the straight joint-space line attains it (it is then the
    ruckig phase-synchronised duration).
    """
    q0, q1 = _ends(stage, p0, p1)
    v, a, j = limits.as_matrix()
    return max(min_time_1d(d, *lim) for d, lim in zip(q1 - q0, zip(v, a, j, strict=True),
                                                       strict=True))


# -- the CasADi planner -------------------------------------------------------------------------
_OBJECTIVES = ("min_time", "min_jerk")


class TrajectoryPlanner:
    """Plans rest-to-rest moves: minimum time, or minimum jerk at a fixed duration.

    The CasADi problem is built once here; :meth:`plan` only sets parameter values, warm-starts
    from the previous solution and solves (see the module docstring for the formulation).

    Args:
        stage: the paper-geometry stage (joint limits act on its U, V, W, X; stroke from it).
        limits: per-joint velocity, acceleration and jerk limits.
        dynamics: motor-force limits through the rigid model, a :class:`DynamicLimits` or a
            ``sim.PlantParams`` (None: kinematic limits only, ``u_ff`` zeros).
        objective: ``"min_time"`` or ``"min_jerk"`` (needs ``duration``).
        duration: the fixed move time for ``"min_jerk"`` [s] (``plan`` may override it).
        n_intervals: grid segments N (accuracy ~0.1 % of the bound at 40).
        solver: CasADi conic plugin for the LP/QP; default ``"highs"`` for the minimum-time LP
            and ``"osqp"`` (tolerance 1e-6, polished) for the minimum-jerk QP, on which
            HiGHS and qrqp stop early here.
        solver_options: extra options for that plugin.
        tol: accepted relative loss of optimality from the tangents of T², T³ (stops the
            Newton iteration on T).
    """

    def __init__(self, stage: Stage, limits: KinematicLimits, *,
                 dynamics: DynamicLimits | Any = None, objective: str = "min_time",
                 duration: float | None = None, n_intervals: int = 40, solver: str | None = None,
                 solver_options: dict[str, Any] | None = None, tol: float = 1e-6,
                 max_iterations: int = 30) -> None:
        self.h = _require_paper(stage)
        if not isinstance(limits, KinematicLimits):
            raise ParameterError("limits must be a KinematicLimits", name="limits")
        if objective not in _OBJECTIVES:
            raise ParameterError(f"objective must be one of {_OBJECTIVES}, got {objective!r}",
                                 name="objective", value=objective)
        if not (isinstance(n_intervals, int) and 4 <= n_intervals <= 1000):
            raise ParameterError(f"n_intervals must be an int in [4, 1000], got {n_intervals!r}",
                                 name="n_intervals", value=n_intervals)
        if dynamics is not None and not isinstance(dynamics, DynamicLimits):
            try:  # a sim.PlantParams
                dynamics = DynamicLimits.from_params(dynamics)
            except AttributeError as err:
                raise ParameterError("dynamics must be a DynamicLimits or a PlantParams, got "
                                     f"{type(dynamics).__name__}", name="dynamics") from err
        self.stage, self.limits, self.dynamics = stage, limits, dynamics
        self.objective, self.n = objective, n_intervals
        self.duration = None if duration is None else positive(duration, "duration")
        self.tol, self.max_iterations = positive(tol, "tol"), int(max_iterations)
        if dynamics is not None:  # fail early if friction leaves no force at all
            dynamics.usable_force(stage, limits.velocity)
        self._scale = (1.0, 1.0, 1.0) if objective == "min_time" else (
            float(n_intervals), float(n_intervals) ** 2, float(n_intervals) ** 3)
        t0 = time.perf_counter()
        self._build(solver, solver_options or {})
        self.build_time = time.perf_counter() - t0
        self._ratio = 1.0005  # typical T / T_estimate of the 40-segment grid: the first guess

    # decision vector: [T, s (N+1), y1 (N+1), y2 (N+1), y3 (N), σ (N+1, with dynamics)]
    def _build(self, solver: str | None, solver_options: dict[str, Any]) -> None:
        n, dtau, inf = self.n, 1.0 / self.n, ca.inf
        T = ca.SX.sym("T")
        # Decision variables y1, y2, y3 = (s', s'', jerk) / scale. The minimum-jerk QP uses the
        # increments per grid step (scale n, n², n³), which keeps its rows O(1): OSQP needs
        # that; the minimum-time LP solves faster with HiGHS unscaled.
        scale = self._scale
        s = ca.SX.sym("s", n + 1)
        y1, y2, y3 = ca.SX.sym("y1", n + 1), ca.SX.sym("y2", n + 1), ca.SX.sym("y3", n)
        s1, s2, jerk = y1 * scale[0], y2 * scale[1], y3 * scale[2]
        w1, w2, w3 = s1 / n, s2 / n**2, jerk / n**3  # increments per grid step
        dyn = self.dynamics is not None
        sig = ca.SX.sym("sigma", n + 1) if dyn else ca.SX.sym("sigma", 0)
        # parameters: T_k, κ_v, κ_a, κ_j, then per node A (4), B (4), s'_ref, and usable (4)
        Tk, kv, ka, kj = (ca.SX.sym(name) for name in ("Tk", "kv", "ka", "kj"))
        coeff_a = ca.SX.sym("A", n + 1, 4) if dyn else None
        coeff_b = ca.SX.sym("B", n + 1, 4) if dyn else None
        s1_ref = ca.SX.sym("s1ref", n + 1) if dyn else None
        usable = ca.SX.sym("ubar", 4) if dyn else None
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
            assert coeff_a is not None and coeff_b is not None  # set when dyn
            assert s1_ref is not None and usable is not None
            nvec = self.stage.internal_mode(Pose2D())
            for i in range(4):
                u = (coeff_a[:, i] * s2 + coeff_b[:, i] * (2 * s1_ref * s1 - s1_ref**2)
                     + nvec[i] * sig)
                add(u - usable[i] * t2, -inf, 0)
                add(u + usable[i] * t2, 0, inf)
        x = ca.vertcat(T, s, y1, y2, y3, sig)
        params = [Tk, kv, ka, kj]
        if dyn:
            assert coeff_a is not None and coeff_b is not None  # set when dyn
            assert s1_ref is not None and usable is not None
            params += [ca.vec(coeff_a), ca.vec(coeff_b), s1_ref, usable]
        p = ca.vertcat(*params)
        g = ca.vertcat(*rows)
        self._lbg, self._ubg = np.concatenate(lower), np.concatenate(upper)
        opts: dict[str, Any] = {"error_on_fail": False}
        if solver is None:
            solver = "highs" if self.objective == "min_time" else "osqp"
            if solver == "osqp":
                opts["osqp"] = {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                                "max_iter": 100000, "polish": True}
        if solver == "qrqp":
            opts.update(print_iter=False, print_header=False, print_info=False)
        elif solver == "highs":
            opts["highs"] = {"output_flag": False}
        opts.update(solver_options)
        try:
            self._solver = ca.qpsol("trajectory_lp", solver, {"x": x, "p": p, "f": f, "g": g},
                                    opts)
        except RuntimeError as err:
            raise ParameterError(f"CasADi conic solver {solver!r} is not usable here: {err}",
                                 name="solver", value=solver) from err
        self._nx = x.numel()
        self.solver_name = solver

    def _bounds(self, lo_s: float, hi_s: float, T_fixed: float | None) -> tuple[np.ndarray, ...]:
        n, inf = self.n, np.inf
        lbx, ubx = np.full(self._nx, -inf), np.full(self._nx, inf)
        lbx[0], ubx[0] = (1e-6, 1e3) if T_fixed is None else (T_fixed, T_fixed)
        s_idx = slice(1, n + 2)
        lbx[s_idx], ubx[s_idx] = lo_s, hi_s
        # rest to rest: s(0) = 0, s(1) = 1, s' = s'' = 0 at both ends
        for idx, val in ((1, 0.0), (n + 1, 1.0), (n + 2, 0.0), (2 * n + 2, 0.0),
                         (2 * n + 3, 0.0), (3 * n + 3, 0.0)):
            lbx[idx] = ubx[idx] = val
        return lbx, ubx

    def _unpack(self, x: np.ndarray) -> tuple[Any, ...]:
        """(T, s, s', s'', jerk, σ') from the decision vector (scaled-time units)."""
        n = self.n
        k1, k2, k3 = self._scale
        return (float(x[0]), x[1:n + 2].copy(), x[n + 2:2 * n + 3] * k1,
                x[2 * n + 3:3 * n + 4] * k2, x[3 * n + 4:4 * n + 4] * k3, x[4 * n + 4:])

    def _force_excess(self, x: np.ndarray, dq: np.ndarray, z0: np.ndarray, dz: np.ndarray,
                      usable: np.ndarray) -> float:
        """Largest relative excess of the exact force rows at solution ``x`` over ū T²."""
        assert self.dynamics is not None  # called only with force rows (usable set)
        h = self.h
        T, s, s1, s2, _, sig = self._unpack(x)
        z = z0 + np.outer(s, dz)
        pose, _, _ = _pose_terms(z, z, z, h)
        coeff_a, coeff_b = _force_coefficients(self.stage, self.dynamics, dq, pose, dz)
        u = coeff_a * s2[:, None] + coeff_b * (s1**2)[:, None] + np.outer(
            sig, self.stage.internal_mode(Pose2D()))
        scale = self.dynamics.force_limit * T**2
        return float(np.max(np.abs(u) - usable * T**2) / scale)

    def plan(self, p0: Pose2D, p1: Pose2D, *, duration: float | None = None) -> Trajectory:
        """Plan the move p0 → p1 (rest to rest).

        Args:
            p0: start pose (x, y [m], phi [rad]).
            p1: goal pose (x, y [m], phi [rad]).
            duration: fixed duration for ``"min_jerk"`` [s] (default: the constructor's).

        Raises:
            TrajectoryInfeasible: the ends are beyond the stroke, the limits cannot be met in
                the fixed duration, or the solver failed (``diagnostics`` has its stats).
        """
        t_start = time.perf_counter()
        q0, q1 = _ends(self.stage, p0, p1)
        dq = q1 - q0
        if not np.any(np.abs(dq) > 0):
            return Trajectory(self.stage, p0, p1, q0, q1, _QuinticLaw(0.0), self.dynamics,
                              self.objective, {"iterations": 0})
        T_fixed = None
        if self.objective == "min_jerk":
            T_fixed = duration if duration is not None else self.duration
            if T_fixed is None:
                raise ParameterError("min_jerk needs a duration", name="duration")
            T_fixed = positive(T_fixed, "duration")
        d = np.abs(dq)
        with np.errstate(divide="ignore"):
            kappa = [float(np.min(row / d)) for row in self.limits.as_matrix()]
        lo_s, hi_s = _stroke_interval(q0, dq, self.stage.stroke)
        lbx, ubx = self._bounds(lo_s, hi_s, T_fixed)
        h = self.h
        z0 = _z_of_pose(p0, h)
        dz = _z_of_pose(p1, h) - z0
        # first guess: the exact 1-D bound of the line (with the motors' acceleration capacity)
        acc, usable = kappa[1], None
        if self.dynamics is not None:
            usable = self.dynamics.usable_force(self.stage, self.limits.velocity, d > _STILL)
            acc = min(acc, _force_capacity(self.stage, self.dynamics, usable, q0, q1, p0, p1))
        T_estimate = min_time_1d(1.0, kappa[0], acc, kappa[2])
        Tk = T_fixed if T_fixed is not None else T_estimate * self._ratio
        warm: dict[str, Any] = {}
        # where the force rows are first linearised: the quintic's s(τ) and s'(τ)
        tau = np.linspace(0.0, 1.0, self.n + 1)
        s_nodes = tau**3 * (10 + tau * (-15 + 6 * tau))
        s1_nodes = 30 * tau**2 * (1 - tau) ** 2
        x0 = warm.get("x")
        status: list[str] = []
        for it in range(1, self.max_iterations + 1):
            pvals = [Tk, *kappa]
            if self.dynamics is not None:
                z = z0 + np.outer(s_nodes, dz)
                pose, _, _ = _pose_terms(z, z, z, h)
                ca_, cb_ = _force_coefficients(self.stage, self.dynamics, dq, pose, dz)
                assert usable is not None  # set above when dynamics is not None
                pvals = [*pvals, *ca_.T.ravel(), *cb_.T.ravel(), *s1_nodes, *usable]
            args: dict[str, Any] = {"p": np.array(pvals, dtype=float), "lbx": lbx, "ubx": ubx,
                                    "lbg": self._lbg, "ubg": self._ubg}
            if x0 is not None:
                args.update(x0=x0, lam_x0=warm.get("lam_x"), lam_g0=warm.get("lam_g"))
            sol = self._solver(**{k: v for k, v in args.items() if v is not None})
            stats = self._solver.stats()
            status.append(str(stats.get("return_status", "")))
            if not stats.get("success", False):
                raise TrajectoryInfeasible(
                    f"{self.objective} plan failed: solver {self.solver_name} returned "
                    f"{status[-1]!r} (iteration {it}, T_k = {Tk:.6g} s)",
                    diagnostics={"stats": stats, "iterations": it, "T_k": Tk,
                                 "statuses": status})
            x = np.asarray(sol["x"]).ravel()
            warm = {"x": x, "lam_x": np.asarray(sol["lam_x"]).ravel(),
                    "lam_g": np.asarray(sol["lam_g"]).ravel()}
            x0 = x
            T_new = float(x[0])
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
                diagnostics={"statuses": status, "T_k": Tk})
        _, s_nodes, s1_nodes, s2_nodes, jerk, _ = self._unpack(x)
        law = _JerkLaw(Tk if T_fixed is None else T_fixed,
                       np.column_stack([s_nodes, s1_nodes, s2_nodes]), jerk)
        info = {"iterations": it, "solve_time_s": time.perf_counter() - t_start,
                "solver": self.solver_name, "statuses": status, "estimate": T_estimate}
        return Trajectory(self.stage, p0, p1, q0, q1, law, self.dynamics, self.objective, info)


__all__ = ["DynamicLimits", "JOINT_MAP", "KinematicLimits", "Trajectory", "TrajectoryArrays",
           "TrajectoryPlanner", "fastest_quintic", "kinematic_bound", "min_time_1d",
           "quintic_trajectory"]
