"""StagePlant validation against physics: refinement, geometric fights, stick-slip, end stops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from joint_pid import KP, JointPID

from visalign_opt import Pose2D, paper_stage
from visalign_opt.sim import PlantParams, StagePlant

FRICTIONLESS = dict(friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0)
OFFSET = 50e-6  # base offset along U's axis [m]


def hold(plant: StagePlant, ctrl: JointPID, seconds: float, q_ref: np.ndarray) -> list:
    """Run ``ctrl`` holding ``q_ref`` for ``seconds``; return all states."""
    states, state = [], plant.state
    for _ in range(round(seconds / 1e-3)):
        state = plant.step(ctrl(state.encoders, q_ref))
        states.append(state)
    return states


def forced_trajectory(params: PlantParams, substep: float, scale: float) -> np.ndarray:
    """Pose (x, y, h/2·φ) and carriages over 0.2 s under smooth open-loop forces, (200, 7)."""
    plant = StagePlant(params=params, substep=substep)
    out = []
    for k in range(200):
        t = k * 1e-3
        u = scale * np.array([9 * math.sin(100 * t), 6 * math.sin(80 * t),
                              -8 * math.sin(100 * t), 5 * math.sin(130 * t)])
        s = plant.step(u)
        out.append(np.r_[s.pose.x, s.pose.y, 0.075 * s.pose.phi, s.carriage])
    assert not s.stop_hit.any()
    return np.array(out)


@pytest.mark.parametrize("params, scale, tol, order", [
    (PlantParams(**FRICTIONLESS, limb_damping_ratio=0.0), 0.3, 1e-10, 1.8),
    (PlantParams(**FRICTIONLESS), 0.3, 1e-10, 0.9),
    (PlantParams(), 1.0, 2e-8, 0.9),
], ids=["conservative", "damped", "friction"])
def test_halving_the_substep_converges(params, scale, tol, order):
    """Halving the sub-step changes a 0.2 s trajectory by < tol, at the scheme's order.

    Stated tolerances: 1e-10 m without friction, 2e-8 m with stick-slip friction. Position
    Verlet is second order for the conservative part; the explicit damping and the non-smooth
    stick/slip switches make it first order (with tiny constants) otherwise.
    """
    h = StagePlant().substep
    a, b, c = (forced_trajectory(params, h / d, scale) for d in (1, 2, 4))
    e1, e2 = np.abs(a - b).max(), np.abs(b - c).max()
    assert e1 < tol
    assert math.log2(e1 / e2) > order
    assert np.abs(a).max() > 1e-5  # the trajectory really moves


def test_geometric_error_with_joint_pd_settles_at_series_stiffness_times_inconsistency():
    """Four joint PDs fighting a 50 µm U offset hold nᵀf = k_s · n_U · δ, k_s = (1/k + 1/kp)⁻¹."""
    stage = paper_stage()
    params = PlantParams(**FRICTIONLESS, encoder_resolution=0.0)
    plant = StagePlant(stage, params, true_stage=stage.perturbed(axis_offsets=[OFFSET, 0, 0, 0]))
    states = hold(plant, JointPID(), 0.5, np.zeros(4))
    k_s = 1.0 / (1.0 / params.limb_stiffness + 1.0 / KP)
    n_u = stage.internal_mode()[0]
    expected = k_s * n_u * OFFSET
    assert states[-1].internal_force == pytest.approx(expected, rel=1e-4)
    np.testing.assert_allclose(states[-1].limb_forces, expected * stage.internal_mode(),
                               rtol=1e-3)
    # equal series springs put the platform at the true geometry's least-squares pose
    true_ls = plant.true_stage.forward(np.zeros(4))
    np.testing.assert_allclose(states[-1].pose.as_array(), true_ls.as_array(), atol=1e-10)


def test_geometric_error_with_integral_action_winds_up_to_the_force_limit():
    """With joint integrators nᵀf follows k n_U δ (1 − e^{−t/τ}), τ = (k + kp)/ki.

    It does so until all four motors saturate at nᵀu = Σ|u_max|/2.
    """
    stage = paper_stage()
    params = PlantParams(**FRICTIONLESS, encoder_resolution=0.0)
    plant = StagePlant(stage, params, true_stage=stage.perturbed(axis_offsets=[OFFSET, 0, 0, 0]))
    ki = params.limb_stiffness + KP  # τ = 1 s
    states = hold(plant, JointPID(ki=ki), 2.5, np.zeros(4))
    n_u = stage.internal_mode()[0]
    s_inf = params.limb_stiffness * n_u * OFFSET  # 500 N, more than the drives can give
    s_pd = 1.0 / (1.0 / params.limb_stiffness + 1.0 / KP) * n_u * OFFSET
    for k in (199, 499, 999):
        t = (k + 1) * 1e-3
        predicted = s_inf - (s_inf - s_pd) * math.exp(-t)
        assert states[k].internal_force == pytest.approx(predicted, rel=0.02)
    assert states[-1].internal_force == pytest.approx(2 * params.force_limit, rel=1e-6)
    np.testing.assert_allclose(np.abs(states[-1].u_applied), params.force_limit)


def test_three_axis_hold_stays_at_the_passive_axis_friction_level():
    """With X unpowered the same PIDs cannot fight the offset: at rest |nᵀf| ≤ 2 F_s(X)."""
    stage = paper_stage()
    params = PlantParams.three_axis()
    plant = StagePlant(stage, params, true_stage=stage.perturbed(axis_offsets=[OFFSET, 0, 0, 0]))
    states = hold(plant, JointPID(ki=params.limb_stiffness + KP, active=(1, 1, 1, 0)), 2.0,
                  np.zeros(4))
    at_rest = [s for s in states if s.stuck.all() and np.abs(s.velocity[:2]).max() < 1e-6]
    assert len(at_rest) > 100
    bound = 2.0 * params.friction_static
    assert max(abs(s.internal_force) for s in at_rest) <= bound * 1.01
    assert max(abs(s.limb_forces[3]) for s in at_rest) <= params.friction_static * 1.01
    # nothing winds up: no motor anywhere near its limit late in the hold
    assert max(np.abs(s.u_applied).max() for s in states[1000:]) < 0.2 * params.force_limit


def ramp(params: PlantParams, speed: float, seconds: float = 1.2) -> tuple[np.ndarray, ...]:
    """Follow a slow x ramp through four joint PIDs; return (stuck_U, c_U, error_U) traces."""
    stage = paper_stage()
    plant = StagePlant(stage, params)
    ctrl = JointPID(ki=2.05e7)
    state, stuck, pos, err = plant.state, [], [], []
    for k in range(round(seconds / 1e-3)):
        q_ref = stage.inverse(Pose2D(speed * (k + 1) * 1e-3, 0.0, 0.0))
        state = plant.step(ctrl(state.encoders, q_ref))
        stuck.append(state.stuck[0])
        pos.append(state.carriage[0])
        err.append(state.carriage[0] - q_ref[0])
    return np.array(stuck[200:]), np.array(pos[200:]), np.array(err[200:])


def stick_phases(stuck: np.ndarray) -> int:
    """Number of stick phases that start after a slip."""
    return int(np.sum(stuck[1:] & ~stuck[:-1]))


def test_slow_ramp_shows_stick_slip_with_stribeck_friction():
    """A 100 µm/s ramp sticks and slips repeatedly when F_s > F_c (paper Fig. 15).

    There is no creep while stuck; with F_s = F_c the same ramp slides smoothly.
    """
    stuck, pos, err = ramp(PlantParams(), 1e-4)
    assert stick_phases(stuck) >= 5
    assert np.ptp(err) > 2e-6  # saw-tooth tracking error of microns
    held = stuck[1:] & stuck[:-1]
    np.testing.assert_array_equal(pos[1:][held], pos[:-1][held])  # stuck means not moving
    stuck_c, _, err_c = ramp(PlantParams(friction_static=5.0), 1e-4)
    assert stick_phases(stuck_c) == 0
    assert np.abs(err_c).max() < 0.5e-6


@pytest.mark.parametrize("x_target, hits", [(2.9e-3, False), (3.2e-3, True)])
def test_hard_stop_is_hit_only_past_the_stroke(x_target, hits):
    """A smooth move to x = 2.9 mm hits nothing; to 3.2 mm hits U and W (only), latched.

    The stop holds the carriage within the PD force / stop stiffness of the stroke.
    """
    stage = paper_stage()
    params = PlantParams()
    plant = StagePlant(stage, params)
    ctrl, state = JointPID(), plant.state
    for k in range(400):  # quintic move over 0.25 s, then hold
        r = min((k + 1) * 1e-3 / 0.25, 1.0)
        x = x_target * r**3 * (10 - 15 * r + 6 * r**2)
        state = plant.step(ctrl(state.encoders, stage.inverse(Pose2D(x, 0, 0), check=False)))
    last = state
    expect = np.array([hits, False, hits, False])
    np.testing.assert_array_equal(last.stop_hit, expect)
    np.testing.assert_array_equal(last.at_stop, expect)
    if hits:
        pen = np.abs(last.carriage[[0, 2]]) - stage.stroke
        push = KP * (x_target - stage.stroke)  # PD force at the stop [N]
        assert np.all(pen > 0)
        assert np.all(pen < 1.2 * push / params.hard_stop_stiffness + params.friction_static
                      / params.hard_stop_stiffness)
        plant.reset()
        assert not plant.state.stop_hit.any()
    else:
        assert np.all(np.abs(last.carriage) < stage.stroke)
