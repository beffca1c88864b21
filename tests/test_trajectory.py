"""Trajectory planner and baselines: limits, boundary conditions, closure, bounds, dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ruckig

from visalign_opt import Pose2D, paper_stage
from visalign_opt.control import Reference, TrajectorySample
from visalign_opt.control.trajectory import (
    KinematicLimits,
    TrajectoryPlanner,
    fastest_quintic,
    kinematic_bound,
    min_time_1d,
    nominal_friction,
    quintic_trajectory,
    usable_force,
)
from visalign_opt.exceptions import InputError, ParameterError, TrajectoryInfeasible
from visalign_opt.params import PlantParams

STAGE = paper_stage()
LIMITS = KinematicLimits()  # 50 mm/s, 2 m/s², 100 m/s³
# force-limited comparison: kinematic limits set near the drives' capability (DESIGN §7)
FAST_LIMITS = KinematicLimits(velocity=0.1, acceleration=50.0, jerk=1e4)
DESIGN_MOVE = (Pose2D(0.75e-3, 0.025e-3, math.radians(-0.5)), Pose2D())
REL = 1e-3  # allowed limit excess on dense sampling (0.1 %)


def ruckig_duration(q0: np.ndarray, q1: np.ndarray, limits: KinematicLimits) -> float:
    """Phase-synchronised ruckig duration of the rest-to-rest joint move q0 → q1."""
    otg, inp, traj = ruckig.Ruckig(4), ruckig.InputParameter(4), ruckig.Trajectory(4)
    inp.current_position, inp.target_position = list(q0), list(q1)
    inp.max_velocity = list(limits.velocity)
    inp.max_acceleration = list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)
    inp.synchronization = ruckig.Synchronization.Phase
    otg.calculate(inp, traj)
    return traj.duration


def random_moves(rng: np.random.Generator, count: int) -> list[tuple[Pose2D, Pose2D]]:
    """Rest-to-rest moves between random poses within ±1 mm, ±1°."""
    scale = np.array([1e-3, 1e-3, math.radians(1.0)])
    return [(Pose2D(*rng.uniform(-1, 1, 3) * scale), Pose2D(*rng.uniform(-1, 1, 3) * scale))
            for _ in range(count)]


@pytest.fixture(scope="module")
def planner() -> TrajectoryPlanner:
    """One minimum-time planner with the default kinematic limits, reused across tests."""
    return TrajectoryPlanner(STAGE, LIMITS)


def dense(traj, per_segment: int = 10, n_intervals: int = 40) -> np.ndarray:
    """Times at 10× the planner's grid, plus both ends."""
    return np.linspace(0.0, traj.duration, per_segment * n_intervals + 1)


def test_min_time_1d_matches_ruckig():
    """The analytic 1-D bound equals ruckig's duration in every profile regime."""
    for d, v, a, j in [(1e-3, 0.05, 2.0, 100.0), (1e-5, 0.05, 2.0, 100.0),
                       (2e-4, 0.05, 2.0, 100.0), (1e-3, 0.1, 50.0, 1e4),
                       (5e-3, 0.01, 2.0, 1e4), (1e-4, 0.2, 0.5, 20.0)]:
        lim = KinematicLimits(velocity=v, acceleration=a, jerk=j)
        expected = ruckig_duration(np.zeros(4), np.array([d, 0.0, 0.0, 0.0]), lim)
        assert min_time_1d(d, v, a, j) == pytest.approx(expected, rel=1e-9)


def test_design_anchor_bound_is_76_65_ms():
    """The bound for DESIGN §7's move is 76.65 ms (ruckig with phase synchronisation)."""
    p0, p1 = DESIGN_MOVE
    q0, q1 = STAGE.inverse(p0), STAGE.inverse(p1)
    assert ruckig_duration(q0, q1, LIMITS) == pytest.approx(0.07665, abs=1e-5)
    assert kinematic_bound(STAGE, p0, p1, LIMITS) == pytest.approx(
        ruckig_duration(q0, q1, LIMITS), rel=1e-9)


def test_min_time_within_1pct_above_ruckig(planner, rng):
    """Minimum time is ≥ the ruckig bound and ≤ 1.01× it on the anchor and random moves."""
    for p0, p1 in [DESIGN_MOVE, *random_moves(rng, 12)]:
        bound = ruckig_duration(STAGE.inverse(p0), STAGE.inverse(p1), LIMITS)
        T = planner.plan(p0, p1).duration
        assert bound * (1 - 1e-9) <= T <= 1.01 * bound


def test_per_joint_limits_bounds(rng):
    """With unequal per-joint limits T ≥ ruckig's per-joint bound and ≤ 1.01× the line's bound."""
    limits = KinematicLimits(velocity=[0.05, 0.03, 0.05, 0.02], acceleration=[2.0, 1.0, 3.0, 2.0],
                             jerk=[100.0, 50.0, 100.0, 200.0])
    planner = TrajectoryPlanner(STAGE, limits)
    for p0, p1 in random_moves(rng, 4):
        q0, q1 = STAGE.inverse(p0), STAGE.inverse(p1)
        # ruckig falls back from phase to time synchronisation here (closure not kept), so
        # its duration is only a lower bound; the line's own bound is the 1-D time of s
        d = np.abs(q1 - q0)
        line = min_time_1d(1.0, *(float(np.min(row / d)) for row in limits.as_matrix()))
        traj = planner.plan(p0, p1)
        assert ruckig_duration(q0, q1, limits) * (1 - 1e-9) <= traj.duration
        assert line * (1 - 1e-9) <= traj.duration <= 1.01 * line
        assert traj.closure_drift() <= 1e-9
        arr = traj.sample_many(dense(traj))
        assert np.all(np.abs(arr.qd) <= limits.velocity * (1 + REL))
        assert np.all(np.abs(arr.qdd) <= limits.acceleration * (1 + REL))


def test_kinematic_limits_hold_on_dense_sampling(planner, rng):
    """Velocity, acceleration, jerk and stroke stay within 0.1 % at 10× the grid."""
    v, a, j = LIMITS.as_matrix()
    for p0, p1 in random_moves(rng, 6):
        traj = planner.plan(p0, p1)
        t = dense(traj)
        arr = traj.sample_many(t)
        assert np.all(np.abs(arr.qd) <= v * (1 + REL))
        assert np.all(np.abs(arr.qdd) <= a * (1 + REL))
        assert np.all(np.abs(arr.qddd) <= j * (1 + REL))
        assert np.all(np.abs(arr.q) <= STAGE.stroke * (1 + REL))
        # the reported derivatives are the derivatives: a secant of a cubic is the mid-point
        # velocity plus q⃛·Δt²/24
        step = t[1] - t[0]
        fd_vel = np.diff(arr.q, axis=0) / step
        mid_vel = traj.sample_many(0.5 * (t[1:] + t[:-1])).qd
        assert np.max(np.abs(fd_vel - mid_vel)) <= j.max() * step**2 / 12
        fd_jerk = np.diff(arr.qdd, axis=0) / np.diff(t)[:, None]
        assert np.all(np.abs(fd_jerk) <= j * (1 + REL))


def test_rest_to_rest_boundaries_exact(planner):
    """At and beyond the ends the sample is exactly the end pose, at rest."""
    p0, p1 = DESIGN_MOVE
    for traj in (planner.plan(p0, p1), quintic_trajectory(STAGE, p0, p1),
                 fastest_quintic(STAGE, p0, p1, LIMITS)):
        for t, pose in ((-1.0, p0), (0.0, p0), (traj.duration, p1), (traj.duration + 1.0, p1)):
            smp = traj.sample(t)
            assert isinstance(smp, TrajectorySample)
            np.testing.assert_array_equal(smp.q, STAGE.inverse(pose))
            assert smp.pose == pose
            for arr in (smp.qd, smp.qdd, smp.velocity, smp.acceleration, smp.u_ff):
                np.testing.assert_array_equal(arr, 0.0)


def test_closure_drift_below_1e9(planner, rng):
    """U + W − V − X stays below 1e-9 m along planned and quintic moves."""
    for p0, p1 in random_moves(rng, 4):
        for traj in (planner.plan(p0, p1), quintic_trajectory(STAGE, p0, p1),
                     fastest_quintic(STAGE, p0, p1, LIMITS)):
            assert traj.closure_drift() <= 1e-9


def test_pose_and_velocity_agree_with_kinematics(planner, rng):
    """Sampled poses satisfy IK(pose) = q and J(pose)·velocity = q̇ (the stage's own model)."""
    p0, p1 = random_moves(rng, 1)[0]
    traj = planner.plan(p0, p1)
    arr = traj.sample_many(np.linspace(0, traj.duration, 97))
    np.testing.assert_allclose(STAGE.inverse(arr.pose), arr.q, rtol=0, atol=1e-15)
    jac = STAGE.jacobian(arr.pose)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", jac, arr.velocity), arr.qd, atol=1e-12)
    # pose acceleration: central differences of the pose velocity
    t = np.linspace(0.2, 0.8, 7) * traj.duration
    eps = 1e-6 * traj.duration
    fd = (traj.sample_many(t + eps).velocity - traj.sample_many(t - eps).velocity) / (2 * eps)
    np.testing.assert_allclose(traj.sample_many(t).acceleration, fd, rtol=1e-4, atol=1e-6)


def test_trajectory_is_a_reference(planner):
    """Trajectory implements the Reference protocol with (3,) and (4,) sample arrays."""
    traj = planner.plan(*DESIGN_MOVE)
    assert isinstance(traj, Reference)
    smp = traj.sample(0.3 * traj.duration)
    assert smp.velocity.shape == smp.acceleration.shape == (3,)
    assert smp.q.shape == smp.qd.shape == smp.qdd.shape == smp.u_ff.shape == (4,)


def test_replan_equals_fresh_planner(planner, rng):
    """A planner that has planned before gives the same duration as a freshly built one."""
    p0, p1 = random_moves(rng, 1)[0]
    warm = planner.plan(p0, p1).duration
    fresh = TrajectoryPlanner(STAGE, LIMITS).plan(p0, p1).duration
    assert warm == pytest.approx(fresh, rel=1e-6)


def test_quintic_at_0p6s_is_7p8_times_the_bound():
    """The paper's 0.6 s quintic is ~7.8× the bound for DESIGN §7's move."""
    p0, p1 = DESIGN_MOVE
    ratio = quintic_trajectory(STAGE, p0, p1).duration / ruckig_duration(
        STAGE.inverse(p0), STAGE.inverse(p1), LIMITS)
    assert ratio == pytest.approx(7.83, abs=0.01)


def test_fastest_quintic_touches_its_binding_limit(rng):
    """The fastest quintic exceeds no limit and reaches one of them (sampled peaks)."""
    v, a, j = LIMITS.as_matrix()
    for p0, p1 in random_moves(rng, 5):
        traj = fastest_quintic(STAGE, p0, p1, LIMITS)
        t = np.concatenate([[1e-9 * traj.duration], np.linspace(0, traj.duration, 4001)])
        arr = traj.sample_many(t)
        use = max(np.max(np.abs(arr.qd) / v), np.max(np.abs(arr.qdd) / a),
                  np.max(np.abs(arr.qddd) / j))
        assert 1 - 1e-3 <= use <= 1 + 1e-9
        assert traj.duration >= kinematic_bound(STAGE, p0, p1, LIMITS)


def test_min_jerk_is_the_quintic_when_limits_are_slack():
    """Minimum jerk at fixed T with slack limits converges to the quintic (Euler–Lagrange)."""
    p0, p1 = Pose2D(), Pose2D(1e-3, 0.5e-3, 0.01)
    T = 0.25
    traj = TrajectoryPlanner(STAGE, LIMITS, objective="min_jerk", duration=T).plan(p0, p1)
    assert traj.duration == T
    t = np.linspace(0, T, 501)
    quintic = quintic_trajectory(STAGE, p0, p1, T).sample_many(t)
    err = np.abs(traj.sample_many(t).q - quintic.q).max()
    assert err <= 1e-3 * np.abs(STAGE.inverse(p1) - STAGE.inverse(p0)).max()


def test_min_jerk_respects_binding_limits():
    """Minimum jerk at a duration near the bound stays within the limits on dense sampling."""
    p0, p1 = DESIGN_MOVE
    T = 1.05 * kinematic_bound(STAGE, p0, p1, LIMITS)
    traj = TrajectoryPlanner(STAGE, LIMITS, objective="min_jerk").plan(p0, p1, duration=T)
    arr = traj.sample_many(dense(traj))
    v, a, j = LIMITS.as_matrix()
    assert np.all(np.abs(arr.qd) <= v * (1 + REL))
    assert np.all(np.abs(arr.qdd) <= a * (1 + REL))
    assert np.all(np.abs(arr.qddd) <= j * (1 + REL))


def test_infeasible_limits_raise():
    """Infeasible requests raise TrajectoryInfeasible.

    These are a fixed duration below the bound, friction above the force limit, or a goal
    beyond the stroke.
    """
    p0, p1 = DESIGN_MOVE
    short = 0.9 * kinematic_bound(STAGE, p0, p1, LIMITS)
    with pytest.raises(TrajectoryInfeasible) as info:
        TrajectoryPlanner(STAGE, LIMITS, objective="min_jerk").plan(p0, p1, duration=short)
    assert "stats" in info.value.diagnostics
    with pytest.raises(TrajectoryInfeasible):
        TrajectoryPlanner(STAGE, LIMITS, dynamics=PlantParams(force_limit=5.0))
    with pytest.raises(TrajectoryInfeasible):
        fastest_quintic(STAGE, p0, Pose2D(4e-3, 0, 0), LIMITS)


def test_zero_move_is_a_hold(planner):
    """Planning p → p gives a zero-duration trajectory resting at p."""
    pose = Pose2D(1e-4, -2e-4, 1e-3)
    for traj in (planner.plan(pose, pose), fastest_quintic(STAGE, pose, pose, LIMITS)):
        assert traj.duration == 0.0
        smp = traj.sample(0.01)
        assert smp.pose == pose
        np.testing.assert_array_equal(smp.qd, 0.0)


def test_feedforward_can_be_added_to_a_kinematic_plan(planner):
    """with_feedforward adds u_ff equal to that of a plan made with the same model."""
    dyn = PlantParams()
    traj = planner.plan(*DESIGN_MOVE)
    assert not np.any(traj.sample(0.3 * traj.duration).u_ff)
    smp = traj.with_feedforward(dyn).sample(0.3 * traj.duration)
    limb = smp.u_ff - dyn.carriage_mass * smp.qdd - nominal_friction(smp.qd, dyn)
    mass = np.array([dyn.platform_mass, dyn.platform_mass, dyn.platform_inertia])
    np.testing.assert_allclose(STAGE.jacobian(smp.pose).T @ limb, mass * smp.acceleration,
                               atol=1e-9)


def test_bad_arguments_raise_parameter_errors():
    """Bad limits, objectives and pose types raise the library's ParameterError."""
    with pytest.raises(ParameterError):
        KinematicLimits(velocity=-1.0)
    with pytest.raises(InputError):
        KinematicLimits(jerk=[1.0, 2.0])
    with pytest.raises(ParameterError):
        TrajectoryPlanner(STAGE, LIMITS, objective="fastest")
    with pytest.raises(ParameterError):
        quintic_trajectory(STAGE, (0, 0, 0), Pose2D())
    with pytest.raises(ParameterError):
        TrajectoryPlanner(STAGE.perturbed(h_scale=1.001), LIMITS)
    with pytest.raises(ParameterError):
        TrajectoryPlanner(STAGE, LIMITS, dynamics=200.0)
    with pytest.raises(ParameterError):  # fewer than three motors cannot move 3 DOF
        TrajectoryPlanner(STAGE, LIMITS, dynamics=PlantParams(powered=(True, True, False, False)))
    with pytest.raises(ParameterError):
        quintic_trajectory(STAGE, Pose2D(), Pose2D(1e-4, 0, 0), dynamics=200.0)


# -- motor-force limits ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def force_planners() -> dict[str, TrajectoryPlanner]:
    """Minimum-time planners for the 4-axis and the 3-axis (X passive) stage."""
    return {"4": TrajectoryPlanner(STAGE, FAST_LIMITS, dynamics=PlantParams()),
            "3": TrajectoryPlanner(STAGE, FAST_LIMITS, dynamics=PlantParams.three_axis())}


def test_four_axes_beat_three_on_y_and_phi_equal_on_x(force_planners):
    """With force limits the 4-axis stage is faster on y and φ moves and equal on pure x."""
    durations = {name: [pl.plan(Pose2D(), goal).duration
                        for goal in (Pose2D(1e-3, 0, 0), Pose2D(0, 1e-3, 0),
                                     Pose2D(0, 0, math.radians(1.0)))]
                 for name, pl in force_planners.items()}
    x4, y4, r4 = durations["4"]
    x3, y3, r3 = durations["3"]
    assert x3 == pytest.approx(x4, rel=1e-6)
    assert y3 > 1.05 * y4
    assert r3 > 1.01 * r4


def test_peak_acceleration_matches_rigid_body_physics(force_planners):
    """Pure-y peak acceleration is 2ū/(M + 2m) with four motors and ū₃/(M + 2m) with three."""
    p = PlantParams()
    moving = p.platform_mass + 2 * p.carriage_mass
    friction = p.friction_static + p.friction_viscous * 0.1
    expected = {"4": 2 * (p.force_limit - friction) / moving,
                "3": (p.force_limit - 2 * friction) / moving}
    for name, pl in force_planners.items():
        traj = pl.plan(Pose2D(), Pose2D(0, 1e-3, 0))
        peak = np.abs(traj.sample_many(dense(traj)).acceleration[:, 1]).max()
        assert peak == pytest.approx(expected[name], rel=2e-3)


def test_feedforward_forces_obey_limits_and_newton(force_planners, rng):
    """u_ff stays within ±u_max, is 0 on the passive axis and satisfies Jᵀ f = M p̈."""
    p = PlantParams()
    mass = np.array([p.platform_mass, p.platform_mass, p.inertia])
    for name, pl in force_planners.items():
        dyn = pl.dynamics
        for p0, p1 in random_moves(rng, 3):
            traj = pl.plan(p0, p1)
            arr = traj.sample_many(dense(traj))
            assert np.all(np.abs(arr.u_ff) <= p.force_limit * (1 + REL))
            if name == "3":
                np.testing.assert_array_equal(arr.u_ff[:, 3], 0.0)
            # limb forces from the carriage balance, platform wrench from Newton
            limb = arr.u_ff - p.carriage_mass * arr.qdd - nominal_friction(arr.qd, dyn)
            wrench = np.einsum("kij,ki->kj", STAGE.jacobian(arr.pose), limb)
            np.testing.assert_allclose(wrench, arr.acceleration * mass, atol=1e-6)
            quintic = fastest_quintic(STAGE, p0, p1, FAST_LIMITS, dynamics=dyn)
            assert quintic.duration >= traj.duration
            u_q = quintic.sample_many(np.linspace(0, quintic.duration, 401)).u_ff
            assert np.all(np.abs(u_q) <= p.force_limit * (1 + REL))


def test_scalar_sample_equals_vectorised_sample():
    """sample(t) (scalar fast path) equals sample_many([t]) before, during and after a move."""
    stage = paper_stage()
    p0, p1 = Pose2D(1e-4, -2e-4, 3e-3), Pose2D(-6e-4, 4e-4, -5e-3)
    planner = TrajectoryPlanner(stage, KinematicLimits())
    for traj in (planner.plan(p0, p1), quintic_trajectory(stage, p0, p1, 0.6)):
        for t in np.concatenate([[-0.1, 0.0], np.linspace(0, traj.duration, 37)[1:-1],
                                 [traj.duration, traj.duration + 1.0]]):
            one, many = traj.sample(t), traj.sample_many([t])
            assert np.allclose(one.pose.as_array(), many.pose[0], rtol=0, atol=1e-15)
            for name in ("velocity", "acceleration", "q", "qd", "qdd"):
                assert np.allclose(getattr(one, name), getattr(many, name)[0], rtol=1e-12,
                                   atol=1e-15), name


def test_plan_does_not_depend_on_earlier_plans():
    """The same move planned before and after other moves gives the identical trajectory."""
    planner = TrajectoryPlanner(paper_stage(), KinematicLimits())
    p0, p1 = Pose2D(), Pose2D(750e-6, 25e-6, -8.2e-3)
    first = planner.plan(p0, p1)
    planner.plan(Pose2D(), Pose2D(1e-6, -2e-6, 3e-6))
    planner.plan(Pose2D(2e-4, 0, 0), Pose2D(-9e-4, 5e-4, 8e-3))
    again = planner.plan(p0, p1)
    t = np.linspace(0.0, first.duration, 101)
    assert again.duration == first.duration
    assert np.array_equal(again.sample_many(t).q, first.sample_many(t).q)


def test_nominal_friction_is_smoothed_coulomb_plus_viscous():
    """nominal_friction is odd, F_c tanh(v/v_s) + b v, ≈ ±(F_c + b|v|) well above v_s."""
    p = PlantParams()
    v = np.array([-0.01, -1e-4, 0.0, 1e-4, 0.01])
    f = nominal_friction(v, p)
    np.testing.assert_array_equal(f, -nominal_friction(-v, p))
    assert f[2] == 0.0
    assert f[3] == pytest.approx(p.friction_coulomb * math.tanh(1.0) + p.friction_viscous * 1e-4)
    assert f[4] == pytest.approx(p.friction_coulomb + p.friction_viscous * 0.01, rel=1e-12)


def test_usable_force_keeps_the_friction_reserve():
    """Four motors keep F_static + b·v each; with X passive, U, V, W also pull its share."""
    p, v = PlantParams(), np.full(4, 0.05)
    own = p.friction_static + p.friction_viscous * 0.05
    np.testing.assert_allclose(usable_force(p, STAGE, v), p.force_limit - own)
    still = usable_force(p, STAGE, v, moving=[True, False, True, False])
    np.testing.assert_allclose(still, [p.force_limit - own, p.force_limit,
                                       p.force_limit - own, p.force_limit])
    three = usable_force(PlantParams.three_axis(), STAGE, v)
    assert three[3] == 0.0
    # nᵀJ = 0 gives J_X = J_U − J_V + J_W on the paper stage, so g = (1, −1, 1): each powered
    # motor also carries the passive carriage's whole friction
    np.testing.assert_allclose(three[:3], p.force_limit - 2 * own)
    with pytest.raises(TrajectoryInfeasible):
        usable_force(PlantParams(force_limit=5.0), STAGE, v)


def test_baselines_do_not_import_casadi():
    """Importing the trajectory package and its baselines leaves CasADi unimported."""
    import subprocess
    import sys

    code = ("import sys; from visalign_opt.control.trajectory import quintic_trajectory, "
            "fastest_quintic, KinematicLimits; import visalign_opt.control.allocation; "
            "assert 'casadi' not in sys.modules, 'casadi imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_plan_time_budget_is_per_plan_not_per_planner():
    """Hundreds of plans on one planner, each far inside its budget, never hit the limit.

    HiGHS's own time limit counts over the solver's life; passed through, it stopped every
    plan after about a second of cumulative planning.
    """
    planner = TrajectoryPlanner(STAGE, KinematicLimits(velocity=0.05, acceleration=8.0,
                                                       jerk=2000.0), time_limit=0.3)
    for i in range(200):
        planner.plan(Pose2D(), Pose2D(1e-4 * (1 + i % 5), 2e-5, 1e-4))
