"""StagePlant: API, input checks and the basic physics (statics, internal mode, energy)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from visalign_opt import InputError, ParameterError, Pose2D, StrokeError, paper_stage
from visalign_opt.sim import PlantParams, StagePlant

FRICTIONLESS = dict(friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0)


def run(plant: StagePlant, u: np.ndarray, seconds: float, **kw: object):
    """Hold ``u`` for ``seconds`` at the 1 ms control period; return the last state."""
    for _ in range(round(seconds / 1e-3)):
        state = plant.step(u, 1e-3, **kw)
    return state


def test_reset_is_at_rest_at_the_true_pose():
    """After reset the platform sits at the asked true pose with unloaded limbs."""
    stage = paper_stage()
    true = stage.perturbed(axis_offsets=[50e-6, 0, 0, 0])
    plant = StagePlant(stage, true_stage=true)
    pose = Pose2D(1e-3, -0.5e-3, 2e-3)
    state = plant.reset(pose)
    q_true = true.inverse(pose)
    assert state.t == 0.0 and state.pose == pose
    np.testing.assert_allclose(state.carriage, q_true, atol=1e-15)
    np.testing.assert_allclose(state.limb_forces, 0.0, atol=1e-9)
    np.testing.assert_allclose(state.encoders, np.round(q_true / 1e-7) * 1e-7, atol=1e-13)
    assert not state.stop_hit.any() and not state.at_stop.any()


def test_static_hold_with_no_force_does_not_move():
    """With u = 0 and no disturbance a plant at rest stays exactly at rest (stiction)."""
    plant = StagePlant()
    state = run(plant, np.zeros(4), 0.1)
    assert state.pose == Pose2D()
    assert np.all(state.carriage_velocity == 0.0)


def test_internal_mode_forcing_moves_nothing():
    """Motor forces u = s·n leave the platform still and give limb forces s·n (no friction)."""
    stage = paper_stage()
    n = stage.internal_mode()
    plant = StagePlant(stage, PlantParams(**FRICTIONLESS))
    s = 30.0
    state = run(plant, s * n, 0.3)
    np.testing.assert_allclose(state.pose.as_array(), 0.0, atol=1e-13)
    np.testing.assert_allclose(state.limb_forces, s * n, rtol=1e-6)
    assert state.internal_force == pytest.approx(s, rel=1e-6)
    # the carriages squeeze the limbs by s n_i / k each
    np.testing.assert_allclose(state.carriage, s * n / PlantParams().limb_stiffness, rtol=1e-6)


def test_internal_mode_forcing_with_friction_stays_within_static_band():
    """With friction, u = s·n still moves no platform; each limb force is within F_s of s·n."""
    stage = paper_stage()
    n = stage.internal_mode()
    params = PlantParams()
    plant = StagePlant(stage, params)
    state = run(plant, 30.0 * n, 0.3)
    np.testing.assert_allclose(state.pose.as_array(), 0.0, atol=1e-13)
    assert np.all(np.abs(state.limb_forces - 30.0 * n) <= params.friction_static + 1e-9)
    assert np.all(state.stuck)


def test_static_wrench_gives_the_stiffness_deflection():
    """A platform wrench w on stuck carriages deflects the platform by (k JᵀJ)⁻¹ w."""
    stage = paper_stage()
    params = PlantParams()
    plant = StagePlant(stage, params)
    wrench = np.array([4.0, -3.0, 0.03])
    state = run(plant, np.zeros(4), 0.3, disturbance=wrench)
    jac = stage.jacobian(Pose2D())
    expected = np.linalg.solve(params.limb_stiffness * jac.T @ jac, wrench)
    assert np.all(state.stuck)
    np.testing.assert_allclose(state.pose.as_array(), expected, rtol=1e-3)
    # the limbs carry the wrench: Jᵀ f = −w
    np.testing.assert_allclose(jac.T @ state.limb_forces, -wrench, rtol=1e-3, atol=1e-6)


def test_saturation_and_unpowered_axis():
    """Commands are clipped to ±force_limit and ignored on unpowered axes."""
    plant = StagePlant(params=PlantParams.three_axis())
    state = plant.step([500.0, -500.0, 20.0, 80.0])
    np.testing.assert_array_equal(state.u_applied, [200.0, -200.0, 20.0, 0.0])


def test_backdriven_axis_follows_the_platform():
    """An unpowered X carriage is dragged by its limb.

    Over 20 ms its momentum change equals the impulse of −(f_X + F_fric(ċ_X)) (Newton's law
    for the carriage).
    """
    params = PlantParams.three_axis()
    plant = StagePlant(params=params)
    u = np.array([0.0, 30.0, 0.0, 0.0])  # push V (+y): X = −Δy must follow negative
    run(plant, u, 0.01)
    states = [plant.state] + [plant.step(u) for _ in range(20)]
    assert states[-1].pose.y > 1e-6 and states[-1].carriage[3] < -1e-6
    assert not states[-1].stop_hit.any()
    v = np.array([s.carriage_velocity[3] for s in states])
    f = np.array([s.limb_forces[3] for s in states])
    assert np.all(np.abs(v) > 20 * params.stribeck_velocity)  # sliding, Stribeck term gone
    friction = np.sign(v) * params.friction_coulomb + params.friction_viscous * v
    impulse = np.trapezoid(-(f + friction), dx=1e-3)
    momentum = params.carriage_mass * (v[-1] - v[0])
    assert momentum == pytest.approx(impulse, rel=0.02)
    assert np.mean(np.abs(f)) > params.friction_coulomb  # it carries friction and inertia


def test_energy_is_conserved_without_friction_and_damping():
    """With friction and damping off, total mechanical energy has no drift over 1 s.

    Energy is recomputed here from the state (kinetic + k/2 (c − q_true(p))²); the drift is
    the least-squares slope of E(t) times 1 s (the symplectic scheme's bounded fluctuation
    averages out), and that fluctuation shrinks 16× for a 4× shorter sub-step, to ≤ 1e-6.
    """
    params = PlantParams(**FRICTIONLESS, limb_damping_ratio=0.0)
    stage = paper_stage()

    def energy(state: StagePlant) -> float:
        s = state.state
        q = stage.inverse(s.pose, check=False)
        m = np.array([params.platform_mass, params.platform_mass, params.inertia])
        return float(0.5 * m @ s.velocity**2
                     + 0.5 * params.carriage_mass * s.carriage_velocity @ s.carriage_velocity
                     + 0.5 * params.limb_stiffness * np.sum((s.carriage - q) ** 2))

    def trace(substep: float | None) -> np.ndarray:
        plant = StagePlant(stage, params, substep=substep)
        pose = Pose2D(1e-4, -2e-4, 1e-3)
        plant.reset(pose, carriage=stage.inverse(pose) + [1e-6, -2e-6, 0.5e-6, 1e-6],
                    velocity=[1e-3, -2e-3, 1e-2], carriage_velocity=[1e-3, -1e-3, 2e-3, 0.0])
        e = [energy(plant)]
        for _ in range(1000):
            plant.step(np.zeros(4))
            e.append(energy(plant))
        return np.array(e)

    e = trace(None)
    drift = abs(np.polyfit(np.arange(e.size) * 1e-3, e, 1)[0]) * 1.0 / e[0]
    assert drift <= 1e-6
    fluct = np.max(np.abs(e - e[0])) / e[0]
    fine = trace(StagePlant().substep / 4)
    fluct_fine = np.max(np.abs(fine - fine[0])) / fine[0]
    assert 12.0 < fluct / fluct_fine < 20.0  # second order
    assert fluct_fine <= 1e-6


@pytest.mark.parametrize("field, value", [
    ("platform_mass", -1.0), ("carriage_mass", 0.0), ("limb_stiffness", -5.0),
    ("platform_inertia", 0.0), ("force_limit", 0.0), ("friction_coulomb", -1.0),
    ("encoder_resolution", float("nan")), ("hard_stop_stiffness", 0.0),
])
def test_bad_parameters_are_rejected(field, value):
    """Negative masses, stiffnesses, a zero inertia and non-finite values raise ParameterError."""
    with pytest.raises(ParameterError, match=field):
        dataclasses.replace(PlantParams(), **{field: value})


def test_static_below_coulomb_is_rejected():
    """Static friction below Coulomb friction is not a Stribeck curve."""
    with pytest.raises(ParameterError, match="friction_static"):
        PlantParams(friction_coulomb=8.0, friction_static=7.0)


def test_powered_must_be_four_booleans():
    """`powered` needs one boolean per axis."""
    with pytest.raises(ParameterError, match="powered"):
        PlantParams(powered=(True, True, True))  # type: ignore[arg-type]


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("inf")])
def test_bad_dt_is_rejected(dt):
    """A control period that is not finite and positive raises ParameterError."""
    with pytest.raises(ParameterError, match="dt"):
        StagePlant().step(np.zeros(4), dt)


@pytest.mark.parametrize("u", [np.zeros(3), [0.0, 0.0, float("nan"), 0.0], "abcd"])
def test_bad_command_is_rejected(u):
    """A command of the wrong shape or with NaN raises InputError, and the state is kept."""
    plant = StagePlant()
    before = plant.state
    with pytest.raises(InputError):
        plant.step(u)
    assert plant.state is before


def test_bad_disturbance_and_substep_are_rejected():
    """A disturbance not of shape (3,) and a non-positive sub-step are refused."""
    with pytest.raises(InputError, match="disturbance"):
        StagePlant().step(np.zeros(4), disturbance=[1.0, 2.0])
    with pytest.raises(ParameterError, match="substep"):
        StagePlant(substep=0.0)
    with pytest.raises(ParameterError, match="stage"):
        StagePlant(stage="paper")  # type: ignore[arg-type]


def test_force_below_static_friction_moves_nothing_and_above_breaks_away():
    """6 N on one carriage (F_s = 7 N) moves nothing at all in 1 s; 7.5 N breaks it away."""
    plant = StagePlant()
    start = plant.state
    state = run(plant, np.array([6.0, 0.0, 0.0, 0.0]), 1.0)
    np.testing.assert_array_equal(state.carriage, start.carriage)  # no creep, exactly
    assert state.pose == start.pose
    state = run(plant, np.array([7.5, 0.0, 0.0, 0.0]), 0.05)
    assert state.carriage[0] > 1e-7


def test_sliding_reaches_the_coulomb_plus_viscous_terminal_velocity():
    """Pushing U with u drags U and W: the stage slides at v with u = 2 (F_c + σ v)."""
    params = PlantParams()
    plant = StagePlant(params=params)
    u = 10.2
    state = run(plant, np.array([u, 0.0, 0.0, 0.0]), 0.8)
    v_expected = (u / 2 - params.friction_coulomb) / params.friction_viscous
    assert state.velocity[0] == pytest.approx(v_expected, rel=0.01)
    assert state.carriage_velocity[2] == pytest.approx(-v_expected, rel=0.01)  # W = −Δx
    np.testing.assert_allclose(state.carriage_velocity[[1, 3]], 0.0, atol=1e-9)


def test_backlash_lets_the_platform_travel_half_the_gap_before_the_limbs_bite():
    """With stuck carriages and backlash b, a force F_x moves the platform b/2 + F_x/(2k)."""
    params = PlantParams(backlash=2e-6)
    plant = StagePlant(params=params)
    fx = 3.0
    for k in range(500):  # ramp the force in over 0.2 s so the limbs bite gently
        state = plant.step(np.zeros(4), disturbance=[fx * min(k / 200, 1.0), 0.0, 0.0])
    assert np.all(state.stuck)
    np.testing.assert_array_equal(state.carriage, 0.0)  # the bite did not slip a carriage
    expected = params.backlash / 2 + fx / (2 * params.limb_stiffness)
    assert state.pose.x == pytest.approx(expected, rel=1e-3)
    np.testing.assert_allclose(state.limb_forces[[0, 2]], [-fx / 2, fx / 2], rtol=1e-3)


def test_settle_relaxes_a_preload_until_stiction_holds_it():
    """Carriages squeezed along n relax under u = 0 until friction holds |nᵀf| ≤ 2 F_s.

    They may overshoot to the other sign: the limbs are lightly damped.
    """
    stage = paper_stage()
    params = PlantParams()
    plant = StagePlant(stage, params)
    n = stage.internal_mode()
    squeeze = 100.0 / params.limb_stiffness  # 100 N of internal force
    state = plant.reset(carriage=squeeze * n, settle=True)
    assert state.t == 0.0
    assert np.all(state.stuck)
    assert 0.0 < abs(state.internal_force) <= 2 * params.friction_static + 1e-9
    np.testing.assert_allclose(state.pose.as_array(), 0.0, atol=1e-12)


def test_per_axis_friction_scale_sets_each_breakaway_force():
    """friction_scale raises X's static friction: 9 N holds X (F_s 14 N) but moves U (7 N)."""
    params = PlantParams(friction_scale=(1.0, 1.0, 1.0, 2.0))
    stage = paper_stage()
    for axis, moves in ((3, False), (0, True)):
        plant = StagePlant(stage, params)
        u = np.zeros(4)
        u[axis] = 9.0
        state = run(plant, u, 0.05)
        assert bool(abs(state.carriage[axis]) > 1e-7) == moves
    with pytest.raises(ParameterError, match="friction_scale"):
        PlantParams(friction_scale=(1.0, 1.0, 0.0, 1.0))


def test_reset_beyond_the_end_stops_is_refused():
    """A reset that would start a carriage inside its end stop raises StrokeError naming it."""
    plant = StagePlant()
    with pytest.raises(StrokeError, match="U"):
        plant.reset(Pose2D(3.1e-3, 0.0, 0.0))
    assert plant.state.pose == Pose2D()


def test_end_stops_follow_the_true_stage_stroke():
    """The end stops come from the stage's stroke (one source), not from the parameters."""
    plant = StagePlant(paper_stage(stroke=2e-3))
    with pytest.raises(StrokeError, match="2 mm"):
        plant.reset(Pose2D(2.1e-3, 0.0, 0.0))
    plant.reset(Pose2D(1.9e-3, 0.0, 0.0))
