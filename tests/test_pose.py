"""Pose2D: validation and SE(2) algebra against explicit homogeneous matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt import InputError, Pose2D


def homogeneous(p: Pose2D) -> np.ndarray:
    c, s = math.cos(p.phi), math.sin(p.phi)
    return np.array([[c, -s, p.x], [s, c, p.y], [0, 0, 1.0]])


def random_pose(rng: np.random.Generator) -> Pose2D:
    return Pose2D(*rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi))


def test_compose_matches_matrix_product(rng):
    """``a @ b`` equals the product of the homogeneous matrices."""
    for _ in range(50):
        a, b = random_pose(rng), random_pose(rng)
        m = homogeneous(a) @ homogeneous(b)
        ab = a @ b
        assert np.allclose(homogeneous(ab)[:2, 2], m[:2, 2], rtol=0, atol=1e-14)
        assert math.isclose(math.cos(ab.phi), m[0, 0], abs_tol=1e-14)
        assert math.isclose(math.sin(ab.phi), m[1, 0], abs_tol=1e-14)


def test_inverse_gives_identity(rng):
    """``p @ p.inverse()`` maps every point to itself."""
    pts = rng.normal(size=(10, 2))
    for _ in range(20):
        p = random_pose(rng)
        assert np.allclose((p @ p.inverse()).apply(pts), pts, rtol=0, atol=1e-13)
        assert np.allclose((p.inverse() @ p).apply(pts), pts, rtol=0, atol=1e-13)


def test_apply_matches_matrix(rng):
    """apply(points) equals the homogeneous transform of each point; (2,) stays (2,)."""
    p = random_pose(rng)
    pts = rng.normal(size=(7, 2))
    want = (homogeneous(p) @ np.c_[pts, np.ones(7)].T).T[:, :2]
    assert np.allclose(p.apply(pts), want, rtol=0, atol=1e-14)
    assert p.apply(pts[0]).shape == (2,)
    assert np.allclose(p.apply(pts[0]), want[0], rtol=0, atol=1e-14)


def test_frozen_and_array_roundtrip():
    """Pose2D is immutable and survives as_array/from_array."""
    p = Pose2D(1e-3, -2e-3, 0.01)
    with pytest.raises(AttributeError):
        p.x = 2.0  # type: ignore[misc]
    assert Pose2D.from_array(p.as_array()) == p


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "abc", None])
def test_rejects_non_finite(bad):
    """NaN, inf and non-numbers are rejected with InputError."""
    with pytest.raises(InputError):
        Pose2D(bad, 0.0, 0.0)


@pytest.mark.parametrize("field", ["x", "y", "phi"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), np.float64("nan"),
                                 True, "0.5", 1j])
def test_rejects_bad_value_in_any_field(field, bad):
    """A non-finite or non-real value is refused in x, y and phi alike, naming the field."""
    with pytest.raises(InputError, match=f"Pose2D.{field}"):
        Pose2D(**{field: bad})


def test_real_numbers_become_python_floats():
    """Integers and numpy floats are kept as Python floats of the same value."""
    p = Pose2D(1, np.float64(2.5), np.float32(0.25))
    assert [type(v) for v in (p.x, p.y, p.phi)] == [float] * 3
    assert (p.x, p.y, p.phi) == (1.0, 2.5, 0.25)


def test_apply_rejects_wrong_shape():
    """Points must be (N, 2)."""
    with pytest.raises(InputError, match="shape"):
        Pose2D().apply(np.zeros((3, 3)))
