"""Planar rigid poses (SE(2)): the platform pose relative to its home, in the base frame."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import as_array, as_instance, as_points, finite
from .exceptions import InputError, ParameterError


def _angle(phi: object, name: str = "phi") -> float:
    """``phi`` as a finite float [rad] (fast for a finite float), else :class:`InputError`."""
    if type(phi) is float and math.isfinite(phi):
        return phi
    try:
        return finite(phi, name)
    except ParameterError as err:
        raise InputError(str(err), name=name) from None


def rotation(phi: float) -> np.ndarray:
    """Return the 2x2 rotation matrix R(phi) [rad].

    Raises:
        InputError: ``phi`` is not a finite real number.
    """
    phi = _angle(phi)
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def wrap_angle(phi: float) -> float:
    """Wrap an angle [rad] to [-pi, pi).

    Raises:
        InputError: ``phi`` is not a finite real number.
    """
    phi = _angle(phi)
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
        x, y, phi = self.x, self.y, self.phi
        if (type(x) is float and type(y) is float and type(phi) is float
                and math.isfinite(x) and math.isfinite(y) and math.isfinite(phi)):
            return  # the hot path: three finite Python floats are kept as they are
        for name in ("x", "y", "phi"):
            value = getattr(self, name)
            if isinstance(value, float) and math.isfinite(value):  # e.g. a numpy float
                f = float(value)
            else:  # refuses bools, strings, complex, None, NaN and inf with the field's name
                f = _angle(value, f"Pose2D.{name}")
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
        """Return self ∘ other (apply ``other`` first, then ``self``).

        Raises:
            InputError: ``other`` is not a :class:`Pose2D`.
        """
        if not isinstance(other, Pose2D):
            raise InputError(f"can only compose with a Pose2D, got {type(other).__name__}",
                             name="other")
        t = self.rotation @ other.translation + self.translation
        return Pose2D(float(t[0]), float(t[1]), self.phi + other.phi)

    __matmul__ = compose

    def inverse(self) -> Pose2D:
        """Return the inverse pose, so that ``p @ p.inverse()`` is the identity."""
        t = -(self.rotation.T @ self.translation)
        return Pose2D(float(t[0]), float(t[1]), -self.phi)

    def apply(self, points: object) -> np.ndarray:
        """Map points [m] of shape (N, 2) (or a single (2,) point) by this pose."""
        pts, single = as_points(points, "points")
        out = pts @ self.rotation.T + self.translation
        return out[0] if single else out

    def __repr__(self) -> str:
        return f"Pose2D(x={self.x:.9g}, y={self.y:.9g}, phi={self.phi:.9g})"


def as_pose(value: object, name: str = "pose", *, optional: bool = False) -> Any:
    """A :class:`~visalign_opt.pose.Pose2D` (or None with ``optional``), else raise."""
    return as_instance(value, Pose2D, name, optional=optional)
