"""Misalignment: the paper's eqs. 1-5 and the exact rigid fit about the real rotation centre."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt import InputError, MisalignmentError, Pose2D, misalignment, misalignment_paper
from visalign_opt.stage import misalignment_fit


def move_about(points: np.ndarray, pose: Pose2D, center: np.ndarray) -> np.ndarray:
    """R(φ)(L − c) + c + t, written out independently."""
    c, s = math.cos(pose.phi), math.sin(pose.phi)
    rot = np.array([[c, -s], [s, c]])
    return (points - center) @ rot.T + center + np.array([pose.x, pose.y])


def test_exact_fit_lands_mask_on_panel_off_centre(rng):
    """Marks whose midpoint is far from the rotation centre: the fit lands them to 1e-12 m."""
    center = np.array([0.0, 0.0])
    mask = np.array([[-0.06, 0.020], [0.06, 0.020]])  # midpoint 20 mm off the centre
    true = Pose2D(750e-6, 25e-6, -8.2e-3)
    panel = move_about(mask, true, center)
    pose, resid = misalignment_fit(panel, mask, center=center)
    assert np.max(np.abs(move_about(mask, pose, center) - panel)) <= 1e-12
    assert resid <= 1e-12
    # The paper's eqs. 3-5 assume rotation about the marks' midpoint: here they leave the
    # marks 164 µm off (≈ 20 mm × 8.2 mrad), which this test states and checks.
    paper = misalignment_paper(panel, mask)
    miss = np.max(np.linalg.norm(move_about(mask, paper, center) - panel, axis=1))
    assert 150e-6 < miss < 180e-6
    assert math.isclose(paper.phi, true.phi, abs_tol=1e-14)


def test_rotation_centre_matters(rng):
    """With a non-zero centre the fit still satisfies R(φ)(Lᵢ − c) + c + t = Cᵢ."""
    center = np.array([0.01, -0.005])
    mask = rng.uniform(-0.07, 0.07, (4, 2))
    true = Pose2D(-3e-4, 1e-4, 4e-3)
    panel = move_about(mask, true, center)
    pose = misalignment(panel, mask, center=center)
    assert np.allclose(pose.as_array(), true.as_array(), rtol=0, atol=1e-13)


def test_paper_equations_on_midpoint_case():
    """When the midpoint is the rotation centre, eqs. 1-5 and the exact fit agree."""
    mask = np.array([[-0.06, 0.0], [0.06, 0.0]])
    true = Pose2D(1e-4, -2e-4, 1e-3)
    panel = move_about(mask, true, np.zeros(2))
    assert np.allclose(misalignment_paper(panel, mask).as_array(), true.as_array(),
            rtol=0, atol=1e-13)
    assert np.allclose(misalignment(panel, mask).as_array(), true.as_array(), rtol=0, atol=1e-13)


def test_least_squares_residual_with_noise(rng):
    """With noisy marks the RMS residual is reported and equals the explicit RMS."""
    mask = rng.uniform(-0.07, 0.07, (6, 2))
    panel = move_about(mask, Pose2D(1e-4, 0, 2e-3), np.zeros(2)) + rng.normal(0, 1e-6, (6, 2))
    pose, resid = misalignment_fit(panel, mask)
    moved = move_about(mask, pose, np.zeros(2))
    assert math.isclose(resid, math.sqrt(np.mean(np.sum((moved - panel) ** 2, axis=1))))
    assert 0 < resid < 3e-6


def test_coincident_marks_rejected():
    """Coincident marks leave the rotation undefined: MisalignmentError."""
    with pytest.raises(MisalignmentError, match="coincident"):
        misalignment(np.zeros((2, 2)), np.array([[0.0, 0.0], [0.1, 0.0]]))
    with pytest.raises(MisalignmentError, match="coincident"):
        misalignment_paper(np.array([[0.0, 0.0], [0.1, 0.0]]), np.ones((2, 2)))


@pytest.mark.parametrize("panel,mask", [
    (np.zeros((2, 3)), np.zeros((2, 3))),
    (np.zeros((1, 2)), np.zeros((1, 2))),
    (np.array([[0.0, 0.0], [np.nan, 0.0]]), np.array([[0.0, 0.0], [1.0, 0.0]])),
])
def test_bad_shapes_and_values_rejected(panel, mask):
    """Wrong shapes, too few pairs and NaN raise library errors (ValueError subclasses)."""
    with pytest.raises((InputError, MisalignmentError)):
        misalignment(panel, mask)


def test_mismatched_pairs_rejected():
    """Panel and mask marks must pair up."""
    with pytest.raises(MisalignmentError, match="pair"):
        misalignment(np.zeros((3, 2)), np.zeros((2, 2)))


def test_paper_needs_exactly_two_pairs():
    """misalignment_paper is defined for two mark pairs only."""
    with pytest.raises(InputError):
        misalignment_paper(np.eye(3)[:, :2], np.eye(3)[:, :2])
