"""What a controller follows: a time-parametrised reference with joint and task quantities.

:class:`~visalign_opt.control.trajectory.Trajectory` implements :class:`Reference`;
:class:`HoldReference` is the constant reference used for holds and tests;
:class:`PoseQuintic` is the paper's rest-to-rest quintic in pose space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .._validate import _describe, as_array, instant, positive, stroke_limit
from ..exceptions import InputError
from ..pose import Pose2D, as_pose
from ..stage import Stage
from ..stage.kinematics import as_stage


@dataclass(frozen=True)
class TrajectorySample:
    """The reference at one instant.

    Attributes:
        t: time since the start of the move [s].
        pose: platform pose.
        velocity: (ẋ, ẏ, φ̇) [m/s, rad/s], shape (3,).
        acceleration: (ẍ, ÿ, φ̈) [m/s², rad/s²], shape (3,).
        q: joint positions (U, V, W, X) [m], shape (4,).
        qd: joint velocities [m/s], shape (4,).
        qdd: joint accelerations [m/s²], shape (4,).
        u_ff: nominal (feed-forward) motor forces [N], shape (4,); zeros if unknown.
    """

    t: float
    pose: Pose2D
    velocity: np.ndarray
    acceleration: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u_ff: np.ndarray


@runtime_checkable
class Reference(Protocol):
    """Anything a controller can follow."""

    @property
    def duration(self) -> float:
        """Time after which the reference is constant [s]."""
        ...

    def sample(self, t: float) -> TrajectorySample:
        """The reference at time ``t`` [s]; held constant after ``duration``."""
        ...


def as_reference(value: object, name: str = "reference") -> Reference:
    """Something a controller can follow (the :class:`Reference` protocol), else raise.

    Raises:
        InputError: ``value`` has no ``duration`` and ``sample(t)``.
    """
    if not isinstance(value, Reference):
        raise InputError(f"{name} must implement the Reference protocol (duration, sample(t)),"
                         f" got {_describe(value)}", name=name)
    return value


class HoldReference:
    """A constant pose held forever (duration 0).

    Args:
        stage: the stage (its IK).
        pose: the pose held; default home.
        stroke: the usable stroke the pose must be within, ±[m] (a controller's
            ``usable_stroke``: the pose is then refused here, not at the controller's
            ``reset``); default the stage's stroke.

    Raises:
        ParameterError: ``stage`` not a Stage, ``pose`` not a Pose2D, ``stroke`` not in
            (0, stage.stroke].
        StrokeError: the pose beyond the stroke.
    """

    def __init__(self, stage: Stage, pose: Pose2D | None = None, *,
                 stroke: float | None = None) -> None:
        stage = as_stage(stage)
        pose = Pose2D() if pose is None else as_pose(pose)
        limit = stroke_limit(stroke, stage)
        q = stage.inverse(pose)
        if limit < stage.stroke:
            stage.check_stroke(q, limit=limit)
        zeros3, zeros4 = np.zeros(3), np.zeros(stage.n_limbs)
        self._sample = TrajectorySample(0.0, pose, zeros3, zeros3, q, zeros4, zeros4, zeros4)

    @property
    def duration(self) -> float:
        """Always 0: the reference never moves."""
        return 0.0

    def sample(self, t: float) -> TrajectorySample:
        """The held pose at any finite time ``t`` [s]."""
        if type(t) is not float or not math.isfinite(t):
            instant(t, "t")
        return self._sample


class PoseQuintic:
    """Rest-to-rest quintic in pose space (the paper's reference shape), a :class:`Reference`.

    The pose follows p(t) = p0 + (p1 − p0)·s(t/T) with s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, so velocity
    and acceleration are zero at both ends. Joint quantities come from the nominal IK without
    the stroke check, so a goal beyond the stroke is allowed (to exercise the stroke limits);
    the feed-forward forces are zero.

    Args:
        stage: nominal stage for the IK and the Jacobian.
        start: start pose.
        goal: goal pose.
        duration: rise time T [s].
    """

    def __init__(self, stage: Stage, start: Pose2D, goal: Pose2D, duration: float) -> None:
        self.stage = as_stage(stage)
        self._p0 = as_array(as_pose(start, "start").as_array(), "start", (3,))
        self._dp = as_array(as_pose(goal, "goal").as_array(), "goal", (3,)) - self._p0
        self._duration = positive(duration, "duration")

    @property
    def duration(self) -> float:
        """Rise time [s]."""
        return self._duration

    def sample(self, t: float) -> TrajectorySample:
        """The reference at ``t`` [s], held after the end."""
        if type(t) is not float or not math.isfinite(t):
            t = instant(t, "t")
        T = self._duration
        tau = min(max(t / T, 0.0), 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        sd = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        sdd = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau**2) / T**2
        pose = Pose2D(*(self._p0 + self._dp * s))
        jac = self.stage.jacobian(pose)  # (4, 3)
        v, a = self._dp * sd, self._dp * sdd
        return TrajectorySample(t, pose, v, a, self.stage.inverse(pose, check=False), jac @ v,
                                jac @ a, np.zeros(self.stage.n_limbs))
