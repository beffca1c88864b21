"""What a controller follows: a time-parametrised reference with joint and task quantities.

:class:`~visalign_opt.control.trajectory.Trajectory` implements :class:`Reference`;
:class:`HoldReference` is the constant reference used for holds and tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..pose import Pose2D
from ..stage import Stage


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


class HoldReference:
    """A constant pose held forever (duration 0)."""

    def __init__(self, stage: Stage, pose: Pose2D | None = None) -> None:
        pose = Pose2D() if pose is None else pose
        q = stage.inverse(pose)
        zeros3, zeros4 = np.zeros(3), np.zeros(stage.n_limbs)
        self._sample = TrajectorySample(0.0, pose, zeros3, zeros3, q, zeros4, zeros4, zeros4)

    @property
    def duration(self) -> float:
        """Always 0: the reference never moves."""
        return 0.0

    def sample(self, t: float) -> TrajectorySample:
        """The held pose; ``t`` is ignored."""
        return self._sample
