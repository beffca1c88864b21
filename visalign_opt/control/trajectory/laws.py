"""Scalar time laws s: [0, T] → [0, 1] of a rest-to-rest move along a fixed path.

A law (:class:`TimeLaw`) has a ``duration`` T [s] and returns (s, ṡ, s̈, s⃛) at given times,
at rest at s = 0 before the move and at s = 1 after it. :class:`QuinticLaw` is the paper's
profile, :class:`JerkLaw` the planner's piecewise-constant jerk on a grid.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

#: peaks of the quintic σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵'s first three derivatives on [0, 1]
QUINTIC_PEAKS = (15.0 / 8.0, 10.0 / math.sqrt(3.0), 60.0)


class TimeLaw(Protocol):
    """A scalar rest-to-rest time law.

    Attributes:
        duration: T [s]; the law rests at s = 1 from T on.
    """

    duration: float

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """(s, ṡ, s̈, s⃛) [-, 1/s, 1/s², 1/s³] at times t [s], shape (K,): shape (4, K)."""
        ...

    def evaluate_at(self, t: float) -> tuple[float, float, float, float]:
        """(s, ṡ, s̈, s⃛) at one time ``t`` [s]."""
        ...


class QuinticLaw:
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


class JerkLaw:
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


__all__ = ["QUINTIC_PEAKS", "JerkLaw", "QuinticLaw", "TimeLaw"]
