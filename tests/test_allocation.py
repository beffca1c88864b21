"""Tests of the redundant-actuation allocation QP."""

from __future__ import annotations

import numpy as np
import pytest
from problems import STROKE, objective_value, random_instances, solve_reference

from visalign_opt.control.allocation import (
    BACKENDS,
    AllocationProblem,
    AllocationResult,
    Backend,
    Objective,
    RedundantAllocator,
    allocate,
    make_backend,
)
from visalign_opt.exceptions import AllocationInfeasible, InputError, ParameterError
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.stage import paper_stage

STAGE = paper_stage()
PARAMS = PlantParams()


def _solve(inst, backend="daqp"):
    alloc = RedundantAllocator(STAGE, PARAMS, backend=backend, **inst.kwargs)
    problem = alloc.build(inst.pose, inst.wrench, internal_target=inst.internal_target,
                          q=inst.q, qd=inst.qd)
    result = alloc.solve_problem(problem)
    return problem, result


def test_unconstrained_meets_wrench_and_internal_target_exactly():
    """Without active limits and smoothness, Jᵀu = w* and nᵀu = f* to rounding."""
    rng = np.random.default_rng(1)
    alloc = RedundantAllocator(STAGE, PARAMS, smoothness=0.0)
    for _ in range(50):
        pose = Pose2D(*rng.uniform([-2e-3, -2e-3, -0.01], [2e-3, 2e-3, 0.01]))
        wrench = rng.normal(size=3) * [30.0, 30.0, 1.0]
        target = float(rng.normal() * 10)
        res = alloc.allocate(pose, wrench, internal_target=target)
        jac = STAGE.jacobian(pose)
        n = STAGE.internal_mode(pose)
        assert res.found
        np.testing.assert_allclose(jac.T @ res.u, wrench, atol=1e-9)
        assert n @ res.u == pytest.approx(target, abs=1e-9)
        np.testing.assert_allclose(res.wrench_residual, jac.T @ res.u - wrench, atol=1e-12)


def test_problem_data_is_the_stated_objective():
    """build() returns P, q whose cost differences equal ‖Jᵀu−w‖²_W + ρ(nᵀu−f)² + ε‖u−u₀‖²."""
    rng = np.random.default_rng(2)
    rho, eps = 0.05, 1e-3
    alloc = RedundantAllocator(STAGE, PARAMS, internal_weight=rho, smoothness=eps)
    u0 = rng.normal(size=4)
    alloc.reset(u0)
    pose, wrench, target = Pose2D(1e-3, -5e-4, 0.004), np.array([12.0, -7.0, 0.4]), 3.0
    prob = alloc.build(pose, wrench, internal_target=target)
    jac, n = STAGE.jacobian(pose), STAGE.internal_mode(pose)
    w = 1.0 / np.sum(jac**2, axis=0)
    np.testing.assert_allclose(prob.jacobian, jac, atol=1e-15)
    np.testing.assert_allclose(prob.internal_mode, n, atol=1e-12)

    def cost(u):
        r = jac.T @ u - wrench
        return r @ (w * r) + rho * (n @ u - target) ** 2 + eps * np.sum((u - u0) ** 2)

    a, b = rng.normal(size=(2, 4)) * 50
    assert objective_value(prob, a) - objective_value(prob, b) == pytest.approx(
        cost(a) - cost(b), rel=1e-10)


@pytest.mark.parametrize("backend", ["daqp", "active-set"])
def test_matches_independent_dense_solver_on_500_random_instances(backend):
    """Exact backends agree with quadprog to 1e-6 N on 520 instances, bounds and rows active."""
    instances = random_instances(np.random.default_rng(3), 520)
    bound_active = rows_active = 0
    for inst in instances:
        problem, res = _solve(inst, backend)
        ref = solve_reference(problem)
        assert res.found
        np.testing.assert_allclose(res.u, ref, atol=1e-6)
        bound_active += bool(res.active[:4].any()) and not inst.kwargs.get("failed")
        rows_active += bool(res.active[4:].any())
    assert bound_active >= 100
    assert rows_active >= 50


def test_separable_case_is_the_clipped_exact_solution():
    """With ρ = 1, ε = 0 the Hessian is 2I (paper geometry), so u = clip(J⁺ᵀw + f n)."""
    rng = np.random.default_rng(4)
    alloc = RedundantAllocator(STAGE, PARAMS, internal_weight=1.0, smoothness=0.0)
    for _ in range(40):
        pose = Pose2D(*rng.uniform([-2e-3, -2e-3, -0.01], [2e-3, 2e-3, 0.01]))
        wrench = rng.normal(size=3) * [300.0, 300.0, 20.0]
        target = float(rng.normal() * 50)
        jac, n = STAGE.jacobian(pose), STAGE.internal_mode(pose)
        exact = np.linalg.pinv(jac.T) @ wrench + target * n
        res = alloc.allocate(pose, wrench, internal_target=target)
        np.testing.assert_allclose(res.u, np.clip(exact, -200.0, 200.0), atol=1e-9)


@pytest.mark.parametrize("failed", [0, 1, 2, 3])
def test_failed_actuator_is_zero_and_others_carry_the_wrench(failed):
    """A failed actuator gets exactly 0 N; the other three still produce the wrench."""
    rng = np.random.default_rng(5 + failed)
    alloc = RedundantAllocator(STAGE, PARAMS, failed=(failed,), smoothness=0.0)
    for _ in range(20):
        pose = Pose2D(*rng.uniform([-1e-3, -1e-3, -0.005], [1e-3, 1e-3, 0.005]))
        wrench = rng.normal(size=3) * [20.0, 20.0, 0.5]
        res = alloc.allocate(pose, wrench)
        assert res.u[failed] == 0.0
        jac = STAGE.jacobian(pose)
        keep = [i for i in range(4) if i != failed]
        exact3 = np.linalg.solve(jac[keep].T, wrench)  # three actuators, three DOF
        np.testing.assert_allclose(res.u[keep], exact3, atol=1e-3 * np.abs(exact3).max())


@pytest.mark.parametrize("backend", ["active-set", "osqp", "qpsolvers:quadprog", "qpsolvers:proxqp",
                                     "qpsolvers:osqp", "qpsolvers:daqp"])
def test_backends_agree_with_daqp(backend):
    """Every backend returns the same allocation as DAQP (to 1e-5 N) on mixed instances."""
    for inst in random_instances(np.random.default_rng(6), 24):
        problem, ref = _solve(inst)
        alloc = RedundantAllocator(STAGE, PARAMS, backend=backend, **inst.kwargs)
        res = alloc.solve_problem(problem)
        np.testing.assert_allclose(res.u, ref.u, atol=1e-5)


def test_infeasible_request_is_flagged_and_bounds_hold():
    """Too fast near a stop: lenient mode flags it and stays within ±u_max; strict raises."""
    q, qd = np.array([STROKE - 25e-6, 0.0, 0.0, 0.0]), np.array([0.3, 0.0, 0.0, 0.0])
    lenient = RedundantAllocator(STAGE, PARAMS)
    res = lenient.allocate(Pose2D(), [50.0, 0.0, 0.0], q=q, qd=qd)
    assert not res.found and res.status == "infeasible_rows"  # found before the solver
    assert res.safe_command == "braking"
    assert np.all(np.isfinite(res.u)) and np.all(np.abs(res.u) <= 200.0)
    assert res.u[0] == -200.0  # brakes as hard as the bounds allow
    for backend in ("active-set", "osqp"):
        other = RedundantAllocator(STAGE, PARAMS, backend=backend).allocate(
            Pose2D(), [50.0, 0.0, 0.0], q=q, qd=qd)
        assert not other.found and np.all(np.abs(other.u) <= 200.0)
        np.testing.assert_allclose(other.u, res.u, atol=1e-9)  # the same safe command
    strict = RedundantAllocator(STAGE, PARAMS, strict=True)
    with pytest.raises(AllocationInfeasible) as info:
        strict.allocate(Pose2D(), [50.0, 0.0, 0.0], q=q, qd=qd)
    assert info.value.problem is not None
    assert info.value.problem.rows.hi[0] < solve_reach_min(info.value.problem, 0)
    # the error carries what lenient mode returns: the best force-feasible command
    attached = info.value.result
    assert isinstance(attached, AllocationResult) and not attached.found
    assert attached.status == res.status
    np.testing.assert_array_equal(attached.u, res.u)
    np.testing.assert_array_equal(strict.u_prev, 0.0)  # a raised step is not an anchor


def solve_reach_min(problem, row):
    """Smallest value the row can take over the force box (independent of the solver)."""
    g = problem.rows.G[row]
    return float(np.sum(np.minimum(g * problem.lb, g * problem.ub)))


def test_stroke_rows_stop_a_rigid_stage_before_the_stop():
    """Pushed hard towards +x, the rigid nominal dynamics stop inside stroke − margin."""
    dt, margin = 1e-3, 20e-6
    alloc = RedundantAllocator(STAGE, PARAMS, dt=dt, stroke_margin=margin)
    mass = np.diag([PARAMS.platform_mass, PARAMS.platform_mass, PARAMS.inertia])
    p, pd = np.zeros(3), np.zeros(3)
    peak = 0.0
    for _ in range(600):
        pose = Pose2D(*p)
        jac = STAGE.jacobian(pose)
        q, qd = STAGE.inverse(pose, check=False), jac @ pd
        res = alloc.allocate(pose, [150.0, 20.0, 0.0], q=q, qd=qd)
        task_mass = mass + PARAMS.carriage_mass * jac.T @ jac
        pd = pd + dt * np.linalg.solve(task_mass, jac.T @ res.u)
        p = p + dt * pd
        peak = max(peak, float(np.abs(STAGE.inverse(Pose2D(*p), check=False)).max()))
    assert peak <= STROKE - margin + 1e-9
    assert peak > STROKE - margin - 10e-6  # it does get there
    assert np.abs(pd).max() < 1e-4


def test_bad_inputs_raise_library_errors():
    """Wrong shapes, non-finite values and bad options raise the library's own errors."""
    alloc = RedundantAllocator(STAGE, PARAMS)
    with pytest.raises(InputError):
        alloc.allocate(Pose2D(), [1.0, 2.0])
    with pytest.raises(InputError):
        alloc.allocate(Pose2D(), [1.0, np.nan, 0.0])
    with pytest.raises(InputError):
        alloc.allocate(Pose2D(), [1.0, 0.0, 0.0], q=np.zeros(4))
    with pytest.raises(InputError):
        alloc.allocate((0, 0, 0), [1.0, 0.0, 0.0])
    with pytest.raises(ParameterError):
        RedundantAllocator(STAGE, PARAMS, backend="nosuchsolver")
    with pytest.raises(ParameterError):
        RedundantAllocator(STAGE, PARAMS, failed=("Y",))
    with pytest.raises(ParameterError):
        RedundantAllocator(STAGE, PARAMS, failed=(0, 1))
    with pytest.raises(ParameterError):
        RedundantAllocator(STAGE, PARAMS, reserve=250.0)
    with pytest.raises(ParameterError):
        RedundantAllocator(STAGE, PARAMS, cbf_rate=1.5)


def test_fresh_allocator_ignores_recycled_memory(monkeypatch):
    """A new allocator solves correctly even if numpy hands it memory full of NaN."""
    real_empty = np.empty

    def nan_empty(shape, dtype=float, **kwargs):
        out = real_empty(shape, dtype=dtype, **kwargs)
        if np.issubdtype(out.dtype, np.floating):
            out.fill(np.nan)
        return out

    monkeypatch.setattr(np, "empty", nan_empty)
    alloc = RedundantAllocator(paper_stage(), PlantParams())
    monkeypatch.setattr(np, "empty", real_empty)
    res = alloc.allocate(Pose2D(), [30.0, -10.0, 0.5])
    clean = RedundantAllocator(paper_stage(), PlantParams()).allocate(Pose2D(), [30.0, -10.0, 0.5])
    assert res.found and res.status == "optimal"
    np.testing.assert_allclose(res.u, clean.u, rtol=0, atol=1e-9)


def test_solve_problem_leaves_the_live_step_alone():
    """Solving recorded problems changes neither last_problem, u_prev nor the next step."""
    rng = np.random.default_rng(8)
    recorded = [_solve(inst)[0] for inst in random_instances(rng, 12)]
    for backend in ("daqp", "active-set"):
        used, fresh = (RedundantAllocator(STAGE, PARAMS, backend=backend) for _ in range(2))
        q, qd = np.array([2.9e-3, 0.0, -1e-3, 0.0]), np.array([0.01, 0.0, 0.0, 0.0])
        for alloc in (used, fresh):
            alloc.allocate(Pose2D(1e-4, 0, 1e-3), [40.0, -5.0, 0.3], q=q, qd=qd)
        before, anchor = used.last_problem(), used.u_prev.copy()
        for problem in recorded:
            used.solve_problem(problem)
        after = used.last_problem()
        for a, b in ((before.objective.H, after.objective.H), (before.rows.G, after.rows.G),
                     (before.rows.hi, after.rows.hi), (before.lb, after.lb)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(used.u_prev, anchor)
        for k in range(5):  # the live steps after that equal those of an untouched allocator
            pose, wrench = Pose2D(2e-4 * k, 0, 1e-3), [30.0 - k, 5.0, 0.2]
            a = used.allocate(pose, wrench, q=q, qd=qd)
            b = fresh.allocate(pose, wrench, q=q, qd=qd)
            np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9)
            assert a.status == b.status


def test_consecutive_recorded_problems_match_one_shot_solves():
    """solve_problem on a sequence equals solving each problem with a new allocator."""
    recorded = [_solve(inst)[0] for inst in random_instances(np.random.default_rng(9), 16)]
    alloc = RedundantAllocator(STAGE, PARAMS, backend="active-set")
    for problem in recorded:
        one_shot = RedundantAllocator(STAGE, PARAMS, backend="active-set").solve_problem(problem)
        np.testing.assert_allclose(alloc.solve_problem(problem).u, one_shot.u, atol=1e-9)


def test_problem_is_typed_pairs():
    """The objective is Objective(H, c) with H symmetric; the problem is an AllocationProblem."""
    problem = RedundantAllocator(STAGE, PARAMS).build(Pose2D(), [1.0, 2.0, 0.1])
    assert isinstance(problem, AllocationProblem)
    assert isinstance(problem.objective, Objective)
    H, c = problem.objective
    assert H.shape == (4, 4) and c.shape == (4,)
    np.testing.assert_array_equal(H, H.T)


def test_backends_by_name_and_enum():
    """make_backend takes names and Backend members; the registry rejects unknown settings."""
    assert {b.value for b in Backend} <= set(BACKENDS)
    for member in Backend:
        alloc = RedundantAllocator(STAGE, PARAMS, backend=member)
        assert alloc.backend_name == member.value
        assert alloc.allocate(Pose2D(), [10.0, 0.0, 0.0]).found
    with pytest.raises(ParameterError):
        make_backend("daqp", no_such_setting=1.0)
    with pytest.raises(ParameterError):
        make_backend("active-set", eps=1.0)
    with pytest.raises(ParameterError):
        make_backend(3)


def test_one_off_allocate_equals_an_allocator():
    """allocate() (also exported from visalign_opt.control) equals a fresh allocator's answer."""
    from visalign_opt import control

    assert control.allocate is allocate
    pose, wrench = Pose2D(1e-3, 0.0, 2e-3), [20.0, -3.0, 0.4]
    one = allocate(STAGE, pose, wrench, internal_target=2.0, failed=("X",))
    ref = RedundantAllocator(STAGE, PARAMS, failed=("X",), smoothness=0.0).allocate(
        pose, wrench, internal_target=2.0)
    np.testing.assert_array_equal(one.u, ref.u)
