"""4PPR kinematics against the paper's equations, finite differences and closure identities."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt import InputError, KinematicsError, Pose2D, Stage, StrokeError, paper_stage
from visalign_opt.stage import grubler_mobility, paper_limbs

H = 0.15


def paper_ik(x: float, y: float, phi: float, h: float = H) -> np.ndarray:
    """Eqs. 13-16 of Kwon & Park (2005), written out independently of the library."""
    c = h * (math.cos(phi) + math.sin(phi) - 1.0) / 2.0
    return np.array([x + c, y + c, -x + c, -y + c])


def poses_within_stroke(stage: Stage, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random poses over the whole stroke (±3 mm, ±2.3°), keeping those the stroke allows."""
    out = []
    while len(out) < n:
        p = rng.uniform([-3e-3, -3e-3, -0.04], [3e-3, 3e-3, 0.04])
        if np.all(np.abs(stage.inverse(p, check=False)) <= stage.stroke):
            out.append(p)
    return np.array(out)


def general_paper_stage() -> Stage:
    """The paper's geometry through the general limb model only (no closed-form FK)."""
    return Stage(paper_limbs(H), 3e-3)


def test_inverse_equals_paper_eqs_13_16(stage, rng):
    """Stage.inverse equals eqs. 13-16 for random poses."""
    for p in poses_within_stroke(stage, rng, 200):
        assert np.allclose(stage.inverse(p), paper_ik(*p), rtol=0, atol=1e-15)


def test_general_limb_model_equals_closed_form(stage, rng):
    """The general PPR limb model reproduces the paper's closed forms (IK and FK)."""
    general = general_paper_stage()
    for p in poses_within_stroke(stage, rng, 100):
        q = general.inverse(p)
        assert np.allclose(q, paper_ik(*p), rtol=0, atol=1e-15)
        assert np.allclose(general.forward(q).as_array(), stage.forward(q).as_array(),
                rtol=0, atol=1e-13)


@pytest.mark.parametrize("which", ["paper", "general", "perturbed"])
def test_forward_inverts_inverse_over_whole_stroke(which, rng):
    """FK(IK(p)) = p to 1e-12 m / 1e-12 rad, from ±1 mm, ±1° up to the stroke."""
    stage = {"paper": paper_stage(), "general": general_paper_stage(),
             "perturbed": paper_stage().perturbed(
                 base_offsets=rng.normal(0, 1e-4, (4, 2)), h_scale=1.003,
                 axis_tilt=[1e-3, 0, -2e-3, 0])}[which]
    small = rng.uniform([-1e-3, -1e-3, -math.radians(1)], [1e-3, 1e-3, math.radians(1)], (100, 3))
    for p in np.vstack([small, poses_within_stroke(stage, rng, 200)]):
        q = stage.inverse(p, check=False)
        got = stage.forward(q).as_array()
        assert np.max(np.abs(got - p)) <= 1e-12


def test_jacobian_matches_central_differences(rng):
    """Each Jacobian column equals a central finite difference of inverse()."""
    for stage in (paper_stage(), paper_stage().perturbed(base_offsets=rng.normal(0, 1e-3, (4, 2)),
                                                         axis_tilt=rng.normal(0, 1e-2, 4))):
        for p in rng.uniform([-2e-3, -2e-3, -0.03], [2e-3, 2e-3, 0.03], (30, 3)):
            jac = stage.jacobian(p)
            for k, step in enumerate((1e-6, 1e-6, 1e-6)):
                e = np.zeros(3)
                e[k] = step
                fd = (stage.inverse(p + e, check=False) - stage.inverse(p - e, check=False)) / (
                    2 * step)
                assert np.allclose(jac[:, k], fd, rtol=0, atol=1e-9)


def test_paper_jacobian_is_eq_17(stage, rng):
    """The paper's Jacobian rows are [1,0,a], [0,1,a], [-1,0,a], [0,-1,a], a = h(cos−sin)/2."""
    for phi in rng.uniform(-0.04, 0.04, 20):
        a = H * (math.cos(phi) - math.sin(phi)) / 2
        want = np.array([[1, 0, a], [0, 1, a], [-1, 0, a], [0, -1, a]])
        assert np.allclose(stage.jacobian(Pose2D(0, 0, phi)), want, rtol=0, atol=1e-15)


def test_internal_mode_and_closure_identity(stage, rng):
    """Jᵀn = 0, |n| = 1 and U + W = V + X for every pose; paper stage: n = (1,−1,1,−1)/2."""
    for p in poses_within_stroke(stage, rng, 200):
        n = stage.internal_mode(p)
        assert math.isclose(np.linalg.norm(n), 1.0, abs_tol=1e-14)
        assert np.allclose(stage.jacobian(p).T @ n, 0.0, rtol=0, atol=1e-15)
        assert np.allclose(n, [0.5, -0.5, 0.5, -0.5], rtol=0, atol=1e-15)
        u, v, w, x = stage.inverse(p)
        assert abs((u + w) - (v + x)) < 1e-16


def test_internal_mode_general_geometry(rng):
    """On a perturbed stage n is still a unit null vector of the true Jᵀ."""
    true = paper_stage().perturbed(base_offsets=rng.normal(0, 1e-3, (4, 2)),
                                   axis_tilt=rng.normal(0, 1e-2, 4), h_scale=1.01)
    for p in rng.uniform([-2e-3, -2e-3, -0.02], [2e-3, 2e-3, 0.02], (20, 3)):
        n = true.internal_mode(p)
        assert math.isclose(np.linalg.norm(n), 1.0, abs_tol=1e-14)
        assert np.allclose(true.jacobian(p).T @ n, 0.0, rtol=0, atol=1e-14)


def test_paper_fig14_forward_3axis(stage):
    """Fig. 14: (U, V, W) = (132.4, −592.6, −1367.6) µm ↦ Δx 750.0 µm, Δy 25.0 µm; cycle 2 too."""
    p = stage.forward_3axis(np.array([132.4, -592.6, -1367.6]) * 1e-6)
    assert math.isclose(p.x * 1e6, 750.0, abs_tol=1e-9)
    assert math.isclose(p.y * 1e6, 25.0, abs_tol=1e-9)
    # the rotation is the one with h(cos + sin − 1)/2 = (U + W)/2 = −617.6 µm
    assert math.isclose(H * (math.cos(p.phi) + math.sin(p.phi) - 1) / 2, -617.6e-6, abs_tol=1e-15)
    p2 = stage.forward_3axis(np.array([-73.4, -3.5, 66.5]) * 1e-6)
    assert math.isclose(p2.x * 1e6, -69.95, abs_tol=1e-9)
    assert math.isclose(p2.y * 1e6, -0.05, abs_tol=1e-9)


def test_forward_3axis_general_geometry(rng):
    """forward_3axis recovers the pose from U, V, W alone on a perturbed stage."""
    true = paper_stage().perturbed(base_offsets=rng.normal(0, 1e-4, (4, 2)))
    for p in rng.uniform([-1e-3, -1e-3, -0.01], [1e-3, 1e-3, 0.01], (20, 3)):
        q = true.inverse(p, check=False)
        assert np.allclose(true.forward_3axis(q[:3]).as_array(), p, rtol=0, atol=1e-12)


def test_inconsistent_readings_are_reported(stage):
    """A reading off the closure gives the LS pose and closure (U+W−V−X)/2; a bound raises."""
    q = stage.inverse(Pose2D(2e-4, -1e-4, 1e-3)) + np.array([1e-6, 0, 0, 0])
    report = stage.forward(q, return_report=True)
    u, v, w, x = q
    assert math.isclose(report.closure, (u + w - v - x) / 2, abs_tol=1e-15)
    assert np.allclose(report.residual, np.array([0.25, -0.25, 0.25, -0.25]) * 1e-6,
            rtol=0, atol=1e-13)
    assert math.isclose(stage.closure_residual(q), 0.5e-6, abs_tol=1e-15)
    with pytest.raises(KinematicsError, match="inconsistent"):
        stage.forward(q, max_inconsistency=0.1e-6)


def test_least_squares_forward_general_equals_paper_on_noise(stage, rng):
    """With noisy readings, Gauss–Newton LS on the general model equals the paper closed form."""
    general = general_paper_stage()
    for p in poses_within_stroke(stage, rng, 30):
        q = stage.inverse(p) + rng.normal(0, 1e-7, 4)
        assert np.allclose(general.forward(q).as_array(), stage.forward(q).as_array(),
                rtol=0, atol=1e-13)


def test_vectorised_forms_match_single(stage, rng):
    """inverse/jacobian/internal_mode on (N, 3) equal the per-pose results."""
    poses = poses_within_stroke(stage, rng, 50)
    q = stage.inverse(poses)
    jac = stage.jacobian(poses)
    assert q.shape == (50, 4) and jac.shape == (50, 4, 3)
    for i, p in enumerate(poses):
        assert np.allclose(q[i], stage.inverse(p), rtol=0, atol=1e-16)
        assert np.allclose(jac[i], stage.jacobian(Pose2D(*p)), rtol=0, atol=1e-16)
    assert np.allclose(stage.internal_mode(poses)[7], stage.internal_mode(poses[7]))


def test_stroke_error_names_joint_and_excess(stage):
    """A pose beyond the stroke raises StrokeError naming the joint and the excess."""
    with pytest.raises(StrokeError) as info:
        stage.inverse(Pose2D(3.5e-3, 0.0, 0.0))
    err = info.value
    assert err.joints == ("U", "W")
    assert np.allclose(err.excess, [0.5e-3, 0.5e-3], rtol=0, atol=1e-15)
    assert "U by 500.0 µm" in str(err)
    q = stage.inverse(Pose2D(3.5e-3, 0.0, 0.0), check=False)
    assert math.isclose(q[0], 3.5e-3, abs_tol=1e-15)
    assert np.allclose(stage.stroke_excess(q), [0.5e-3, 0, 0.5e-3, 0], rtol=0, atol=1e-15)


def test_perturbed_axis_offset_is_encoder_zero_error(stage):
    """A base offset δ along U's axis makes U read δ less at every pose (q0 is kept)."""
    true = stage.perturbed(axis_offsets=[50e-6, 0, 0, 0])
    for p in (Pose2D(), Pose2D(1e-3, 2e-4, 5e-3)):
        assert np.allclose(true.inverse(p) - stage.inverse(p), [-50e-6, 0, 0, 0],
                rtol=0, atol=1e-15)


def test_perturbed_h_scale_changes_rotation_gain(stage):
    """Scaling h scales the rotational Jacobian column by the same factor."""
    true = stage.perturbed(h_scale=1.003)
    assert np.allclose(true.jacobian(Pose2D())[:, 2], 1.003 * stage.jacobian(Pose2D())[:, 2])


def test_grubler_mobility():
    """Grübler gives F = 3 for the 4PPR (paper eq. 6) and for a 3PPR."""
    assert grubler_mobility(10, 12, 12) == 3
    assert paper_stage().mobility == 3
    assert Stage(paper_limbs()[:3]).mobility == 3
    assert paper_stage().redundancy == 1


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros((4, 4)), [np.nan, 0, 0], [0, np.inf, 0]])
def test_bad_pose_input_raises(stage, bad):
    """Wrong pose shapes and non-finite values raise InputError."""
    with pytest.raises(InputError):
        stage.inverse(bad)


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros(5), [np.nan, 0, 0, 0]])
def test_bad_joint_input_raises(stage, bad):
    """forward() needs four finite readings."""
    with pytest.raises(InputError):
        stage.forward(bad)


def test_bad_geometry_raises():
    """Non-positive h or stroke and non-unit axes are rejected."""
    from visalign_opt import StageGeometryError
    from visalign_opt.stage import Limb

    with pytest.raises(InputError):
        paper_stage(h=0.0)
    with pytest.raises(StageGeometryError):
        paper_stage(stroke=0.0)
    with pytest.raises(StageGeometryError, match="unit"):
        Limb(np.zeros(2), np.array([1.0, 1.0]), np.zeros(2), "U")


def test_unreachable_readings_raise(stage):
    """Readings implying |sin| > 1 raise KinematicsError instead of returning NaN."""
    with pytest.raises(KinematicsError):
        stage.forward(np.full(4, 0.1))


@pytest.mark.parametrize("h", [True, "0.15", np.nan, -0.1])
def test_paper_stage_rejects_non_numbers(h):
    """paper_stage accepts real numbers only: bools, strings, NaN, negatives are InputError."""
    with pytest.raises(InputError):
        paper_stage(h=h)


def test_paper_stage_accepts_numpy_scalars():
    """A numpy float is a real number: the same stage as with a Python float."""
    assert np.allclose(paper_stage(h=np.float32(0.15)).inverse(Pose2D(1e-4, 0, 1e-3)),
                       paper_stage(h=0.15).inverse(Pose2D(1e-4, 0, 1e-3)), rtol=0, atol=1e-9)


def test_stroke_must_be_a_number():
    """A stroke given as a string is a StageGeometryError, not a TypeError."""
    from visalign_opt import StageGeometryError

    with pytest.raises(StageGeometryError):
        paper_stage(stroke="3e-3")
