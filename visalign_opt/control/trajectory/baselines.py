"""Baselines and bounds for rest-to-rest moves, and the motor-force model along a line.

The baselines: the paper's quintic, the fastest limit-respecting quintic, the exact 1-D minimum
time and the kinematic lower bound of any path. No CasADi here: the planner (:mod:`.planner`)
builds on these.

Force model along the line q0 → q1 with time law s (rigid nominal model, per node)::

    u·T² = A s'' + B s'² + σ' n        (s' = T ṡ, s'' = T² s̈; friction in the reserve)

with A, B from :func:`force_coefficients` and n the internal mode (σ' is free with four motors
and fixed by the unpowered row with three).
"""

from __future__ import annotations

import math

import numpy as np

from ..._validate import finite, real, stroke_limit
from ...exceptions import ParameterError, StrokeError, StrokeInfeasible
from ...params import PlantParams
from ...pose import Pose2D, as_pose
from ...stage import Stage
from ...stage.kinematics import as_stage
from .laws import QUINTIC_PEAKS, QuinticLaw
from .limits import STILL, KinematicLimits, as_limits, check_dynamics, usable_force
from .trajectory import Trajectory, check_duration, require_paper, z_of_pose


def move_ends(stage: Stage, p0: Pose2D, p1: Pose2D,
              stroke: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """IK of both ends, (q0, q1) [m] each (4,).

    The start must be within the stage's stroke, the goal within ``stroke`` (the usable
    stroke a controller can reach, see :func:`~visalign_opt._validate.stroke_limit`;
    default the stage's).

    Raises:
        ParameterError: ``stage`` not a Stage, an end not a Pose2D, ``stroke`` not in
            (0, stage.stroke].
        StrokeInfeasible: an end beyond its stroke (a TrajectoryInfeasible and a StrokeError).
    """
    stage = as_stage(stage)
    require_paper(stage)
    as_pose(p0, "p0")
    as_pose(p1, "p1")
    limit = stroke_limit(stroke, stage)
    try:
        q0, q1 = stage.inverse(p0), stage.inverse(p1)
        if limit < stage.stroke:
            stage.check_stroke(q1, limit=limit)
    except StrokeError as err:
        raise StrokeInfeasible(f"move end is beyond the stroke: {err}", joints=err.joints,
                               q=err.q, excess=err.excess, limit=err.limit,
                               diagnostics={"joints": err.joints, "q": err.q}) from err
    return q0, q1


def quintic_trajectory(stage: Stage, p0: Pose2D, p1: Pose2D, duration: float = 0.6, *,
                       dynamics: PlantParams | None = None,
                       stroke: float | None = None) -> Trajectory:
    """The paper's reference: a rest-to-rest quintic of ``duration`` [s] (rise time 0.6 s).

    The quintic is applied in joint space with one common profile,
    q(t) = q0 + σ(t/T)(q1 − q0), which keeps U + W = V + X (per-joint profiles of different
    durations would not).

    Args:
        stage: the paper-geometry stage.
        p0: start pose.
        p1: goal pose.
        duration: the move time [s].
        dynamics: the nominal model for ``u_ff`` (None: zeros).
        stroke: the usable stroke the goal must be within, ±[m] (a controller's
            ``usable_stroke``, so that the move is refused here and not at its ``reset``);
            default the stage's stroke.

    Raises:
        ParameterError: ``duration`` not a finite number in (0, 3600] s (see
            :data:`~.trajectory.MAX_DURATION`), an end that is not a :class:`Pose2D`, or
            ``dynamics`` not a :class:`~visalign_opt.params.PlantParams`.
        StrokeInfeasible: an end beyond the stroke (a TrajectoryInfeasible and a
            StrokeError).
    """
    T = check_duration(duration)
    q0, q1 = move_ends(stage, p0, p1, stroke)
    return Trajectory(stage, p0, p1, q0, q1, QuinticLaw(T), check_dynamics(dynamics), "quintic")


def force_capacity(stage: Stage, dyn: PlantParams, usable: np.ndarray, q0: np.ndarray,
                   q1: np.ndarray, p0: Pose2D, p1: Pose2D) -> float:
    """Largest ``|s̈|`` [1/s²] the motors allow along the line (ṡ² terms neglected), both ends."""
    h = float(stage.paper_h)  # type: ignore[arg-type]
    best = np.inf
    for pose in (p0, p1):
        coeff, _ = force_coefficients(stage, dyn, q1 - q0, np.array([pose.as_array()]),
                                      z_of_pose(p1, h) - z_of_pose(p0, h))
        n = stage.internal_mode(pose)
        best = min(best, _max_scale(coeff[0], n, usable, np.array(dyn.powered)))
    return best


def _max_scale(a: np.ndarray, n: np.ndarray, usable: np.ndarray, powered: np.ndarray) -> float:
    """Largest λ such that some σ gives ``|λ aᵢ + σ nᵢ|`` ≤ usableᵢ (= 0 where unpowered)."""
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
                    dynamics: PlantParams | None = None,
                    stroke: float | None = None) -> Trajectory:
    """The shortest joint-space quintic (as :func:`quintic_trajectory`) within ``limits``.

    Its duration is the largest of 15/8·D/v, √(10/√3·D/a), ∛(60·D/j) over the joints (D = ``|Δqᵢ|``)
    and, with ``dynamics``, √(10/√3 / s̈_max) for the motor-force capacity s̈_max at the ends.
    ``stroke``: as for :func:`quintic_trajectory`.
    """
    as_limits(limits)
    q0, q1 = move_ends(stage, p0, p1, stroke)
    dynamics = check_dynamics(dynamics)
    T = _quintic_duration(q1 - q0, limits)
    if dynamics is not None and T > 0:
        usable = usable_force(dynamics, stage, limits.velocity, np.abs(q1 - q0) > STILL)
        cap = force_capacity(stage, dynamics, usable, q0, q1, p0, p1)
        T = max(T, math.sqrt(QUINTIC_PEAKS[1] / cap))
    return Trajectory(stage, p0, p1, q0, q1, QuinticLaw(T), dynamics, "fastest_quintic")


def _quintic_duration(dq: np.ndarray, limits: KinematicLimits) -> float:
    d = np.abs(dq)
    v, a, j = limits.as_matrix()
    return float(max(np.max(QUINTIC_PEAKS[0] * d / v), np.max(np.sqrt(QUINTIC_PEAKS[1] * d / a)),
                     np.max(np.cbrt(QUINTIC_PEAKS[2] * d / j))))


def force_coefficients(stage: Stage, dyn: PlantParams, dq: np.ndarray, pose: np.ndarray,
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
    """Exact minimum time [s] of a rest-to-rest 1-D move under ``|v|``, ``|a|``, ``|j|`` limits.

    The classic 7-phase jerk-limited profile (some phases of zero length): a cruise phase if
    ``distance`` allows reaching ``velocity``, a constant-acceleration phase if the peak
    velocity exceeds a²/j. The limits are > 0; inf means none.
    """
    d = abs(finite(distance, "distance"))
    v, a, j = (_limit(x, name) for x, name in ((velocity, "velocity"),
                                               (acceleration, "acceleration"), (jerk, "jerk")))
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


def _limit(value: object, name: str) -> float:
    """A kinematic limit: a real number > 0, inf allowed (no limit)."""
    v = real(value, name)
    if not v > 0:  # NaN too
        raise ParameterError(f"{name} must be > 0 (inf: no limit), got {value!r}", name=name,
                             value=value)
    return v


def kinematic_bound(stage: Stage, p0: Pose2D, p1: Pose2D, limits: KinematicLimits) -> float:
    """A lower bound on the duration of any rest-to-rest move p0 → p1 under per-joint limits [s].

    Each joint alone needs at least its 1-D time, so the largest of them bounds every path.
    With limits equal for all joints the straight joint-space line attains it (it is then the
    ruckig phase-synchronised duration).
    """
    as_limits(limits)
    q0, q1 = move_ends(stage, p0, p1)
    v, a, j = limits.as_matrix()
    return max(min_time_1d(d, *lim) for d, lim in zip(q1 - q0, zip(v, a, j, strict=True),
                                                       strict=True))


__all__ = ["fastest_quintic", "force_capacity", "force_coefficients", "kinematic_bound",
           "min_time_1d", "move_ends", "quintic_trajectory"]
