"""Cross-check of StagePlant with an independent MuJoCo model of the same stage."""

from __future__ import annotations

import numpy as np
import pytest
from joint_pid import JointPID

from visalign_opt import ParameterError, Pose2D, paper_stage
from visalign_opt.sim import PlantParams, StagePlant
from visalign_opt.sim.mujoco_model import MujocoStage

GENERAL = paper_stage().perturbed(axis_offsets=[50e-6, 0, 0, 0], axis_tilt=[1e-3, 0, -2e-3, 0],
                                  h_scale=1.001)
NO_COULOMB = dict(friction_coulomb=0.0, friction_static=0.0, encoder_resolution=0.0)
TARGET = Pose2D(0.5e-3, -0.3e-3, -1e-3)


def quintic(stage, t: float, start: Pose2D, goal: Pose2D, duration: float = 0.3) -> np.ndarray:
    """Joint reference of a quintic rest-to-rest platform move."""
    r = min(t / duration, 1.0)
    s = r**3 * (10 - 15 * r + 6 * r * r)
    d = goal.as_array() - start.as_array()
    return stage.inverse(Pose2D(*(start.as_array() + s * d)))


@pytest.mark.parametrize("stage", [paper_stage(), GENERAL], ids=["paper", "general"])
def test_mujoco_joints_agree_with_inverse_kinematics_over_a_motion(stage):
    """Over a PD-driven move the MuJoCo carriage slides equal Stage.inverse(platform) ≤ 0.01 µm.

    Friction is off: it is not kinematics, and MuJoCo's soft friction rows loosen the chain.
    """
    sim = MujocoStage(stage, PlantParams(**NO_COULOMB))
    start = Pose2D(0.3e-3, -0.2e-3, 1e-3)
    sim.reset(start)
    np.testing.assert_allclose(sim.carriage, stage.inverse(start), atol=1e-15)
    ctrl = JointPID(ki=0.0)
    worst, moved = 0.0, 0.0
    for k in range(400):
        sim.step(ctrl(sim.carriage, quintic(stage, (k + 1) * 1e-3, start, TARGET)))
        worst = max(worst, np.abs(sim.carriage - stage.inverse(sim.pose, check=False)).max())
        moved = max(moved, abs(sim.pose.x - start.x))
    assert worst <= 1e-8
    assert moved > 1e-4  # it really moved


@pytest.mark.parametrize("stage", [paper_stage(), GENERAL], ids=["paper", "general"])
def test_mujoco_internal_mode_forcing_moves_nothing(stage):
    """Motor forces u = s·n (n of this stage's Jᵀ) leave the MuJoCo platform still."""
    sim = MujocoStage(stage, PlantParams(**NO_COULOMB))
    sim.reset()
    n = stage.internal_mode(Pose2D())
    for _ in range(200):
        sim.step(50.0 * n)
    np.testing.assert_allclose(sim.pose.as_array(), 0.0, atol=1e-9)
    # a net force along any task direction does move it (the check can fail)
    sim.step(50.0 * stage.jacobian(Pose2D())[:, 0])
    assert abs(sim.velocity[0]) > 1e-4


@pytest.mark.parametrize("powered", [(True,) * 4, (True, True, True, False)],
                         ids=["4-axis", "3-axis"])
def test_one_controller_on_both_plants_reaches_the_same_pose(powered):
    """The same joint PID drives StagePlant and MuJoCo to the same final pose (≤ 0.1 µm).

    Their platform trajectories also agree within 0.1 µm throughout the move.
    """
    stage = paper_stage()
    params = PlantParams(**NO_COULOMB, powered=powered)
    active = np.array(powered, dtype=float)
    ours, theirs = StagePlant(stage, params), MujocoStage(stage, params)
    c_ours, c_theirs = JointPID(1e7, active), JointPID(1e7, active)
    gap = 0.0
    for k in range(700):
        q_ref = quintic(stage, (k + 1) * 1e-3, Pose2D(), TARGET)
        s = ours.step(c_ours(ours.state.encoders, q_ref))
        theirs.step(c_theirs(theirs.encoders(), q_ref))
        diff = (s.pose.as_array() - theirs.pose.as_array()) * [1.0, 1.0, 0.075]
        gap = max(gap, float(np.abs(diff).max()))
    final = (ours.state.pose.as_array() - theirs.pose.as_array()) * [1.0, 1.0, 0.075]
    assert np.abs(final).max() <= 1e-7
    assert gap <= 1e-7
    np.testing.assert_allclose(theirs.pose.as_array(), TARGET.as_array(), atol=1e-6)


def test_mujoco_step_rejects_a_period_off_its_time_grid():
    """A control period that is not a multiple of the MuJoCo time step is refused."""
    with pytest.raises(ParameterError, match="dt"):
        MujocoStage().step(np.zeros(4), 1.1e-4)


@pytest.mark.parametrize("axis_pair, u, slides", [((0, 2), 7.25, True), ((1, 3), 7.25, True),
                                                  ((0, 2), 6.5, False)])
def test_friction_breakaway_and_sliding_agree_with_mujoco(axis_pair, u, slides):
    """Two carriages pushing the same way against 7 N friction each.

    Above it both plants slide the same way at the same speed (0.2 %); below it ours is exactly
    still and MuJoCo's friction (noslip, stiff reference) creeps less than 1 nm.
    """
    params = PlantParams(friction_coulomb=7.0, friction_static=7.0, encoder_resolution=0.0)
    ours, theirs = StagePlant(paper_stage(), params), MujocoStage(paper_stage(), params)
    force = np.zeros(4)
    force[axis_pair[0]], force[axis_pair[1]] = u, -u  # U and −W (V and −X) push the same way
    for _ in range(300):
        state = ours.step(force)
        theirs.step(force)
    direction = axis_pair[0]  # U pushes +x, V pushes +y
    v_ours, v_theirs = state.velocity[direction], theirs.velocity[direction]
    if slides:
        assert v_ours > 1e-3
        assert v_ours == pytest.approx(v_theirs, rel=2e-3)
        assert v_ours < (u - 7.0) / params.friction_viscous  # still short of terminal speed
    else:
        assert state.pose == Pose2D()
        assert np.abs(theirs.pose.as_array()).max() < 1e-9
