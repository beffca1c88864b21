"""Planar rigid poses (SE(2)): the platform pose relative to its home, in the base frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import as_array
from .exceptions import InputError


def rotation(phi: float) -> np.ndarray:
    """Return the 2x2 rotation matrix R(phi) [rad]."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def wrap_angle(phi: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (phi + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar rigid pose: translation (x, y) [m] and rotation phi [rad].

    As a map it sends a point p to R(phi) p + (x, y). Composition follows the
    usual SE(2) rule: ``(a @ b).apply(p) == a.apply(b.apply(p))``.
    """

    x: float = 0.0
    y: float = 0.0
    phi: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "phi"):
            value = getattr(self, name)
            try:
                f = float(value)
            except (TypeError, ValueError) as err:
                raise InputError(f"Pose2D.{name} must be a real number, got {value!r}",
                                 name=name) from err
            if not math.isfinite(f):
                raise InputError(f"Pose2D.{name} must be finite, got {value!r}", name=name)
            object.__setattr__(self, name, f)

    @classmethod
    def from_array(cls, p: object) -> Pose2D:
        """Build from an array-like (x, y, phi) of shape (3,)."""
        x, y, phi = as_array(p, "pose", (3,))
        return cls(float(x), float(y), float(phi))

    def as_array(self) -> np.ndarray:
        """Return (x, y, phi) as a float array of shape (3,)."""
        return np.array([self.x, self.y, self.phi])

    @property
    def translation(self) -> np.ndarray:
        """(x, y) [m], shape (2,)."""
        return np.array([self.x, self.y])

    @property
    def rotation(self) -> np.ndarray:
        """R(phi), shape (2, 2)."""
        return rotation(self.phi)

    def compose(self, other: Pose2D) -> Pose2D:
        """Return self ∘ other (apply ``other`` first, then ``self``)."""
        t = self.rotation @ other.translation + self.translation
        return Pose2D(float(t[0]), float(t[1]), self.phi + other.phi)

    __matmul__ = compose

    def inverse(self) -> Pose2D:
        """Return the inverse pose, so that ``p @ p.inverse()`` is the identity."""
        t = -(self.rotation.T @ self.translation)
        return Pose2D(float(t[0]), float(t[1]), -self.phi)

    def apply(self, points: object) -> np.ndarray:
        """Map points [m] of shape (N, 2) (or a single (2,) point) by this pose."""
        pts = np.asarray(points, dtype=float)
        single = pts.shape == (2,)
        pts = as_array(pts.reshape(1, 2) if single else pts, "points", (None, 2))
        out = pts @ self.rotation.T + self.translation
        return out[0] if single else out

    def __repr__(self) -> str:
        return f"Pose2D(x={self.x:.9g}, y={self.y:.9g}, phi={self.phi:.9g})"
