"""A rest-to-rest move along the straight joint-space line, and its feed-forward forces.

For the paper's square stage the joints are linear in z = (x, y, c) with
c(φ) = h(cos φ + sin φ − 1)/2: q = M z (:data:`JOINT_MAP`). A :class:`Trajectory` follows
q(t) = q0 + s(t)(q1 − q0) with one scalar time law s (:mod:`.laws`), so the closure
U + W = V + X, linear in q, holds on the whole move; the pose follows from z by the exact
inverse of c(φ). With a nominal model (:class:`~visalign_opt.params.PlantParams`) each sample
carries the rigid model's motor forces ``u_ff``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from ..._validate import as_array, count, in_range, instant
from ...exceptions import ParameterError
from ...params import PlantParams
from ...pose import Pose2D
from ...stage import Stage
from ..reference import TrajectorySample
from .laws import TimeLaw
from .limits import check_dynamics, nominal_friction

#: q = M z with z = (x, y, c), the paper stage's joints in generalised coordinates.
JOINT_MAP = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [-1.0, 0.0, 1.0], [0.0, -1.0, 1.0]])
#: the longest move duration a caller may ask for [s] (one hour; a stage move takes seconds)
MAX_DURATION = 3600.0


def check_duration(value: object, name: str = "duration") -> float:
    """A requested move duration [s]: a finite real number in (0, :data:`MAX_DURATION`].

    Raises:
        ParameterError: not a real number (strings, bools, complex, None, arrays), not
            finite, not > 0 or longer than :data:`MAX_DURATION`.
    """
    return in_range(value, name, 0.0, MAX_DURATION, lo_open=True)


# -- geometry of the straight joint-space line --------------------------------------------------
def require_paper(stage: Stage) -> float:
    """The side h [m] of a paper-geometry stage; raises ParameterError for any other stage."""
    if stage.paper_h is None or stage.n_limbs != 4:
        raise ParameterError("trajectory planning needs the paper's square 4PPR geometry "
                             "(a Stage from paper_stage())", name="stage")
    return float(stage.paper_h)


def z_of_pose(pose: Pose2D, h: float) -> np.ndarray:
    """The generalised coordinates z = (x, y, c(φ)) [m] of a pose, shape (3,): q = M z."""
    return np.array([pose.x, pose.y, 0.5 * h * (math.cos(pose.phi) + math.sin(pose.phi) - 1.0)])


def pose_terms(z: np.ndarray, zd: np.ndarray, zdd: np.ndarray, h: float) -> tuple[np.ndarray, ...]:
    """Pose, velocity and acceleration (each (K, 3)) from z and its derivatives (K, 3)."""
    phi = np.arcsin((1.0 + 2.0 * z[:, 2] / h) / math.sqrt(2.0)) - math.pi / 4.0
    a = 0.5 * h * (np.cos(phi) - np.sin(phi))  # dc/dφ
    phid = zd[:, 2] / a
    phidd = (zdd[:, 2] + 0.5 * h * (np.sin(phi) + np.cos(phi)) * phid**2) / a
    pose = np.column_stack([z[:, 0], z[:, 1], phi])
    vel = np.column_stack([zd[:, 0], zd[:, 1], phid])
    acc = np.column_stack([zdd[:, 0], zdd[:, 1], phidd])
    return pose, vel, acc


def stroke_interval(q0: np.ndarray, dq: np.ndarray, stroke: float) -> tuple[float, float]:
    """Range of s for which q0 + s dq stays within ±stroke (contains [0, 1])."""
    lo, hi = -np.inf, np.inf
    for a, b in zip(q0, dq, strict=True):
        if abs(b) > 0:
            e1, e2 = sorted(((-stroke - a) / b, (stroke - a) / b))
            lo, hi = max(lo, e1), min(hi, e2)
    return lo, hi


# -- the trajectory ---------------------------------------------------------------------------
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
    law: TimeLaw
    dynamics: PlantParams | None = None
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
        t = t if type(t) is float and math.isfinite(t) else instant(t, "t")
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
        z0 = z_of_pose(self.start, h)
        return self.q1 - self.q0, z0, z_of_pose(self.goal, h) - z0

    def sample_many(self, t: object) -> TrajectoryArrays:
        """The trajectory at the times ``t`` [s], shape (K,) (vectorised :meth:`sample`)."""
        ts = as_array(t, "t", (None,))
        s = self.law.evaluate(ts)  # (4, K)
        dq = self.q1 - self.q0
        q = self.q0 + np.outer(s[0], dq)
        q[ts >= self.duration] = self.q1
        qd, qdd, qddd = (np.outer(s[i], dq) for i in (1, 2, 3))
        h = float(self.stage.paper_h)  # type: ignore[arg-type]
        z0 = z_of_pose(self.start, h)
        dz = z_of_pose(self.goal, h) - z0
        z = z0 + np.outer(s[0], dz)
        z[ts >= self.duration] = z0 + dz
        pose, vel, acc = pose_terms(z, np.outer(s[1], dz), np.outer(s[2], dz), h)
        pose[ts <= 0] = self.start.as_array()
        pose[ts >= self.duration] = self.goal.as_array()
        u_ff = (np.zeros_like(q) if self.dynamics is None else
                _feedforward(self.stage, self.dynamics, pose, acc, qd, qdd))
        return TrajectoryArrays(ts, pose, vel, acc, q, qd, qdd, qddd, u_ff)

    def with_feedforward(self, dynamics: PlantParams | None) -> Trajectory:
        """The same move with ``u_ff`` computed from ``dynamics`` (limits are not re-checked)."""
        return replace(self, dynamics=check_dynamics(dynamics))

    def closure_drift(self, n_samples: int = 1001) -> float:
        """Largest ``|U + W − V − X|`` over ``n_samples`` (1 to 10⁷) instants [m]."""
        n = count(n_samples, "n_samples")
        q = self.sample_many(np.linspace(0.0, self.duration, n)).q
        return float(np.max(np.abs(q[:, 0] + q[:, 2] - q[:, 1] - q[:, 3])))


def _feedforward(stage: Stage, dyn: PlantParams, pose: np.ndarray, acc: np.ndarray,
                 qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Nominal motor forces [N], (K, 4): carriage inertia + friction + limb forces.

    4 powered axes: the internal force is chosen as close to 0 as the usable force allows;
    an unpowered axis has u = 0 and its limb force follows from its carriage.
    """
    powered = np.array(dyn.powered)
    carriage = dyn.carriage_mass * qdd + nominal_friction(qd, dyn)  # (K, 4)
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


__all__ = ["JOINT_MAP", "MAX_DURATION", "Trajectory", "TrajectoryArrays", "check_duration",
           "pose_terms", "require_paper", "stroke_interval", "z_of_pose"]
