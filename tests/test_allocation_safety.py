"""Safety contract of the allocation QP (DESIGN §6c): no unverified "optimal", a safe command.

Every backend gets the same bad problems, warm (after a normal step, where DAQP and OSQP used to
return the previous command as "optimal"): contradictory rows (joints 0.1 m past the stroke),
rows beyond the force bounds' reach, jointly infeasible rows, NaN / inf / complex requests and
degenerate data. Lenient mode must answer ``found=False`` with the status naming why and a safe
command within the force bounds that accelerates no joint towards a stop its row brakes it
from; strict mode must raise :class:`AllocationInfeasible` with the problem and that result.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from problems import STROKE, TARGET, random_instances, solve_reference

from visalign_opt.control.allocation import (
    BACKENDS,
    AllocationProblem,
    AllocationResult,
    Constraint,
    RedundantAllocator,
)
from visalign_opt.control.allocation._kernels import VERIFY_ATOL, VERIFY_RTOL
from visalign_opt.control.allocation.backends import (
    DAQP_ITER_LIMIT,
    OSQP_MAX_ITER,
    PROXQP_MAX_ITER,
    BackendError,
)
from visalign_opt.control.trajectory import KinematicLimits, TrajectoryPlanner
from visalign_opt.exceptions import AllocationInfeasible, InputError, TrajectoryInfeasible
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.stage import paper_stage

STAGE = paper_stage()
PARAMS = PlantParams()
UMAX = PARAMS.force_limit
TOL = 1e-6  # slack of the assertions on the safe command [N]
ZERO4 = np.zeros(4)

# (name, phi [rad], wrench [N, N, N·m], internal target [N], q [m] or None, qd [m/s], status)
BAD_STEPS = [
    ("past_stroke", 0.0, [20.0, 0.0, 0.0], 0.0, [0.103, 0.0, -0.103, 0.0], ZERO4,
     "contradictory_rows"),
    ("past_stroke_pushing_on", 0.0, [150.0, 0.0, 0.0], 0.0, [0.103, 0.0, -0.103, 0.0],
     [0.01, 0.0, -0.01, 0.0], "contradictory_rows"),
    ("too_fast_near_stop", 0.0, [50.0, 0.0, 0.0], 0.0, [STROKE - 25e-6, 0.0, 0.0, 0.0],
     [0.3, 0.0, 0.0, 0.0], "infeasible_rows"),
    # each row within reach of the force bounds, but not all four at once (found by search)
    ("jointly_infeasible", 0.0, [0.0, 0.0, 0.0], 0.0,
     [-0.002954103542378574, 0.0029667947005023163, 0.00292661839805054,
      0.0029688590464494445],
     [-0.05300159751096956, 0.03784660970180624, 0.0017093842083014453,
      0.010513466467051313], "infeasible_rows"),
    ("nan_q", 0.0, [10.0, 0.0, 0.0], 0.0, [np.nan, 0.0, 0.0, 0.0], ZERO4, "nonfinite_input"),
    ("inf_qd", 0.0, [10.0, 0.0, 0.0], 0.0, ZERO4, [0.0, np.inf, 0.0, 0.0], "nonfinite_input"),
    ("nan_wrench", 0.0, [np.nan, 0.0, 0.0], 0.0, ZERO4, ZERO4, "nonfinite_input"),
    ("inf_wrench", 0.0, [np.inf, 0.0, 0.0], 0.0, None, None, "nonfinite_input"),
    ("nan_phi", np.nan, [10.0, 0.0, 0.0], 0.0, ZERO4, ZERO4, "nonfinite_input"),
    ("nan_preload", 0.0, [10.0, 0.0, 0.0], np.nan, ZERO4, ZERO4, "nonfinite_input"),
    ("complex_q", 0.0, [10.0, 0.0, 0.0], 0.0, np.array([1e-4 + 1j, 0, 0, 0]), ZERO4,
     "nonfinite_input"),
    ("complex_wrench", 0.0, np.array([10.0 + 1j, 0, 0]), 0.0, None, None, "nonfinite_input"),
    ("complex_phi", 1e-3 + 1j, [10.0, 0.0, 0.0], 0.0, None, None, "nonfinite_input"),
    ("huge_q", 0.0, [10.0, 0.0, 0.0], 0.0, [1e300, 0.0, -1e300, 0.0], ZERO4,
     "contradictory_rows"),
    ("huge_qd", 0.0, [10.0, 0.0, 0.0], 0.0, ZERO4, [1e308, 0.0, 0.0, 0.0], "infeasible_rows"),
]

# degenerate but meaningful data: any verified answer, or a safe command, but never a false
# "optimal" (checked independently of the allocator's own check)
DEGENERATE_STEPS = [
    ("at_stop_at_rest", 0.0, [100.0, 0.0, 0.0], 0.0, [STROKE - 20e-6, 0.0, 0.0, 0.0], ZERO4),
    ("past_margin_at_rest", 0.0, [100.0, 0.0, 0.0], 0.0, [STROKE - 5e-6, 0.0, -STROKE + 5e-6,
                                                         0.0], ZERO4),
    ("huge_wrench", 0.0, [1e12, -3e12, 1e10], 0.0, ZERO4, ZERO4),
    ("huge_preload", 0.0, [0.0, 0.0, 0.0], 1e9, ZERO4, ZERO4),
    ("rotation_beyond_reason", 100.0, [10.0, 0.0, 0.5], 0.0, None, None),
    ("near_singular_pose", math.pi / 4, [10.0, 0.0, 0.5], 0.0, None, None),
]


def _allocator(backend, **kwargs):
    """An allocator warmed by one normal step (the failure mode of DESIGN §6c is warm)."""
    alloc = RedundantAllocator(STAGE, PARAMS, backend=backend, **kwargs)
    warm = alloc.allocate_fast(0.0, np.array([20.0, -5.0, 0.1]), 0.0, np.full(4, 1e-4),
                               np.zeros(4))
    assert warm.found
    return alloc


def _arr(value):
    return None if value is None else (value if isinstance(value, np.ndarray)
                                       else np.array(value, dtype=float))


def _rows_hold(problem: AllocationProblem, u: np.ndarray, slack: float = 0.0) -> bool:
    """True when u meets the force bounds and rows to the documented tolerance (+ slack)."""
    G, lo, hi = problem.rows
    g = G @ u
    tol_u = VERIFY_ATOL + VERIFY_RTOL * np.maximum(np.abs(u), 1.0) + slack
    tol_g = VERIFY_ATOL + VERIFY_RTOL * np.maximum(np.abs(g), np.maximum(
        np.where(np.abs(lo) < 1e19, np.abs(lo), 0), np.where(np.abs(hi) < 1e19, np.abs(hi), 0)))
    return bool(np.all(np.isfinite(u)) and np.all(u >= problem.lb - tol_u)
                and np.all(u <= problem.ub + tol_u)
                and np.all((lo <= -1e19) | (g >= lo - tol_g - slack))
                and np.all((hi >= 1e19) | (g <= hi + tol_g + slack)))


def assert_safe(res: AllocationResult, problem: AllocationProblem) -> None:
    """The safe-command contract: finite, within the force bounds, no push towards a stop."""
    u = res.u
    assert not res.found and res.status != "optimal"
    assert res.safe_command in ("active_set_qp", "braking", "zero_force")
    assert u.shape == (4,) and np.all(np.isfinite(u))
    assert np.all(u >= problem.lb - TOL) and np.all(u <= problem.ub + TOL)
    if res.safe_command == "zero_force":
        np.testing.assert_array_equal(u, np.clip(0.0, problem.lb, problem.ub))
        return
    G, lo, hi = problem.rows
    g = G @ u
    braking_up, braking_down = hi < 0.0, lo > 0.0  # at/past a stop or too fast towards it
    assert np.all(g[braking_up] <= TOL), "accelerates a joint into its upper stop"
    assert np.all(g[braking_down] >= -TOL), "accelerates a joint into its lower stop"
    # and no other joint beyond what its row allows (rows widened to admit zero only)
    assert np.all(g <= np.maximum(hi, 0.0) + 1e-3) and np.all(g >= np.minimum(lo, 0.0) - 1e-3)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", BAD_STEPS, ids=[c[0] for c in BAD_STEPS])
def test_bad_step_gives_found_false_and_a_safe_command(backend, case):
    """Every backend: found=False, the status naming why, a safe command (lenient)."""
    _, phi, wrench, target, q, qd, status = case
    alloc = _allocator(backend)
    res = alloc.allocate_fast(phi, _arr(wrench), target, _arr(q), _arr(qd))
    problem = alloc.last_problem()
    assert res.status == status, res.detail
    assert res.detail
    assert_safe(res, problem)
    np.testing.assert_array_equal(alloc.u_prev, res.u)  # lenient: the command is the anchor
    if status == "nonfinite_input":
        assert res.safe_command == "zero_force"
    else:
        assert res.safe_command == "braking"
    # the allocator recovers: the next normal step is solved and verified again
    after = alloc.allocate_fast(0.0, np.array([20.0, -5.0, 0.1]), 0.0, np.full(4, 1e-4),
                                np.zeros(4))
    assert after.found and after.status == "optimal"
    assert _rows_hold(alloc.last_problem(), after.u)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", BAD_STEPS, ids=[c[0] for c in BAD_STEPS])
def test_bad_step_raises_in_strict_mode(backend, case):
    """Strict mode raises AllocationInfeasible with the problem and the lenient result."""
    _, phi, wrench, target, q, qd, status = case
    alloc = _allocator(backend, strict=True)
    anchor = alloc.u_prev.copy()
    with pytest.raises(AllocationInfeasible) as info:
        alloc.allocate_fast(phi, _arr(wrench), target, _arr(q), _arr(qd))
    err = info.value
    assert isinstance(err.problem, AllocationProblem)
    assert isinstance(err.result, AllocationResult)
    assert err.result.status == status and status in str(err)
    assert_safe(err.result, err.problem)
    np.testing.assert_array_equal(alloc.u_prev, anchor)  # a raised step is not an anchor


def test_past_stroke_safe_command_pushes_back():
    """Joints 0.1 m past the stroke (U up, W down): the safe command drives them back."""
    alloc = _allocator("daqp")
    res = alloc.allocate_fast(0.0, np.array([150.0, 0.0, 0.0]), 0.0,
                              np.array([0.103, 0.0, -0.103, 0.0]), np.zeros(4))
    G = alloc.last_problem().rows.G
    assert res.status == "contradictory_rows" and res.safe_command == "braking"
    accel = G @ res.u
    assert accel[0] < -100.0 and accel[2] > 100.0  # both brake away from their stops [N]
    np.testing.assert_allclose(res.u[[0, 2]], [-UMAX, UMAX], atol=1e-3)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", DEGENERATE_STEPS, ids=[c[0] for c in DEGENERATE_STEPS])
def test_degenerate_step_is_verified_or_safe(backend, case):
    """Degenerate data: found only with every bound and row met, else a safe command."""
    _, phi, wrench, target, q, qd = case
    alloc = _allocator(backend)
    res = alloc.allocate_fast(phi, _arr(wrench), target, _arr(q), _arr(qd))
    problem = alloc.last_problem()
    if res.found:
        assert res.status == "optimal"
        assert _rows_hold(problem, res.u)
    else:
        assert_safe(res, problem)


@pytest.mark.parametrize("backend", BACKENDS)
def test_recorded_problems_with_bad_data_are_refused(backend):
    """solve_problem checks the copy first: NaN bounds, crossing bounds, NaN objective."""
    alloc = _allocator(backend)
    good = alloc.build(Pose2D(), [10.0, 0.0, 0.0], q=np.zeros(4), qd=np.zeros(4))
    G, lo, hi = good.rows
    nan_lo = lo.copy()
    nan_lo[1] = np.nan
    crossing = lo.copy()
    crossing[2] = hi[2] + 5.0
    cases = [
        (AllocationProblem(good.objective, good.lb, good.ub, Constraint(G, nan_lo, hi),
                           good.jacobian, good.internal_mode, good.wrench, 0.0),
         "nonfinite_input"),
        (AllocationProblem(good.objective, good.lb, good.ub, Constraint(G, crossing, hi),
                           good.jacobian, good.internal_mode, good.wrench, 0.0),
         "contradictory_rows"),
        (AllocationProblem(good.objective._replace(c=np.full(4, np.nan)), good.lb, good.ub,
                           good.rows, good.jacobian, good.internal_mode, good.wrench, 0.0),
         "nonfinite_input"),
    ]
    for problem, status in cases:
        res = alloc.solve_problem(problem)
        assert res.status == status
        assert_safe(res, problem)
    assert alloc.solve_problem(good).found


def test_crossing_within_tolerance_is_the_midpoint_equality():
    """Bounds crossing by less than the tolerance are met as their midpoint, not refused."""
    alloc = _allocator("daqp")
    good = alloc.build(Pose2D(), [10.0, 0.0, 0.0], q=np.zeros(4), qd=np.zeros(4))
    G, lo, hi = good.rows
    target = float(G[0] @ alloc.solve_problem(good).u)
    lo2, hi2 = lo.copy(), hi.copy()
    lo2[0], hi2[0] = target + 1e-4, target - 1e-4  # crossing by 0.2 mN < 1 mN
    problem = AllocationProblem(good.objective, good.lb, good.ub, Constraint(G, lo2, hi2),
                                good.jacobian, good.internal_mode, good.wrench, 0.0)
    for backend in BACKENDS:
        res = RedundantAllocator(STAGE, PARAMS, backend=backend).solve_problem(problem)
        assert res.found, (backend, res.status, res.detail)
        assert float(G[0] @ res.u) == pytest.approx(target, abs=2e-3)


class _LyingBackend:
    """Claims success with an answer 1 N beyond a force bound."""

    exact = True
    last_status = "solved"

    def solve(self, H, c, G, bl, bu, changed=0):
        return np.array([bu[0] + 1.0, 0.0, 0.0, 0.0])

    def reset(self):
        pass


class _RaisingBackend(_LyingBackend):
    """Raises: a library BackendError, or a foreign error (a bug, not a failed solve)."""

    def __init__(self, error):
        self.error = error

    def solve(self, H, c, G, bl, bu, changed=0):
        raise self.error


def test_claimed_solution_is_checked_and_only_backend_errors_are_caught():
    """A false "solved" is "unverified"; BackendError is "solver_failed"; others propagate."""
    alloc = _allocator("daqp")
    alloc._backend = _LyingBackend()
    res = alloc.allocate_fast(0.0, np.array([10.0, 0.0, 0.0]), 0.0, None, None)
    assert res.status == "unverified" and "force bound of U" in res.detail
    assert res.safe_command == "active_set_qp"  # the exact solver still solves it
    ref = _allocator("active-set").allocate_fast(0.0, np.array([10.0, 0.0, 0.0]), 0.0, None,
                                                 None)
    np.testing.assert_allclose(res.u, ref.u, atol=1e-6)
    alloc._backend = _RaisingBackend(BackendError("boom", backend="test"))
    res = alloc.allocate_fast(0.0, np.array([10.0, 0.0, 0.0]), 0.0, None, None)
    assert res.status == "solver_failed" and "boom" in res.detail
    alloc._backend = _RaisingBackend(RuntimeError("a bug"))
    with pytest.raises(RuntimeError):
        alloc.allocate_fast(0.0, np.array([10.0, 0.0, 0.0]), 0.0, None, None)


def test_osqp_inaccurate_counts_only_when_verified():
    """OSQP stopped early ("solved inaccurate" / iteration limit) is not found unless checked."""
    loose = RedundantAllocator(STAGE, PARAMS, backend="osqp",
                               solver_settings={"max_iter": 3, "eps_abs": 1e-9})
    exact = RedundantAllocator(STAGE, PARAMS, backend="active-set")
    seen = set()
    for inst in random_instances(np.random.default_rng(11), 40):
        if inst.kwargs.get("failed") or inst.kwargs.get("reserve"):
            continue
        problem = exact.build(inst.pose, inst.wrench, internal_target=inst.internal_target,
                              q=inst.q, qd=inst.qd)
        res = loose.solve_problem(problem)
        seen.add(res.status)
        if res.found:
            assert _rows_hold(problem, res.u)
        else:
            assert res.status in ("solver_failed", "unverified")
            assert_safe(res, problem)
    assert seen & {"solver_failed", "unverified"}


@pytest.mark.parametrize("backend", BACKENDS)
def test_feasible_problems_still_match_quadprog(backend):
    """The checks change nothing on good problems: found, verified, equal to quadprog."""
    for inst in random_instances(np.random.default_rng(12), 24):
        alloc = RedundantAllocator(STAGE, PARAMS, backend=backend, **inst.kwargs)
        problem = alloc.build(inst.pose, inst.wrench, internal_target=inst.internal_target,
                              q=inst.q, qd=inst.qd)
        res = alloc.solve_problem(problem)
        assert res.found and res.status == "optimal" and res.safe_command == ""
        np.testing.assert_allclose(res.u, solve_reference(problem), atol=1e-5)


def test_allocate_validates_and_allocate_fast_converts():
    """allocate() refuses non-finite or complex arguments; allocate_fast converts ints."""
    alloc = RedundantAllocator(STAGE, PARAMS)
    with pytest.raises(InputError):
        alloc.allocate(Pose2D(), [1.0, 0.0, 0.0], q=np.array([1e-4 + 1j, 0, 0, 0]),
                       qd=np.zeros(4))
    with pytest.raises(InputError):
        alloc.allocate(Pose2D(), [1.0, 0.0, 0.0], q=[np.nan, 0, 0, 0], qd=np.zeros(4))
    ref = RedundantAllocator(STAGE, PARAMS).allocate_fast(0.0, np.array([10.0, 0.0, 0.0]), 0.0,
                                                          np.zeros(4), np.zeros(4))
    read_only = np.zeros(4)
    read_only.flags.writeable = False
    res = alloc.allocate_fast(0, np.array([10, 0, 0]), 0, np.zeros(4, dtype=int), read_only)
    assert res.found
    np.testing.assert_allclose(res.u, ref.u, atol=1e-9)
    strided = RedundantAllocator(STAGE, PARAMS).allocate_fast(
        0.0, np.zeros(6)[::2] + [10.0, 0.0, 0.0], 0.0, np.zeros(8)[::2], np.zeros(4))
    np.testing.assert_allclose(strided.u, ref.u, atol=1e-9)
    assert alloc.allocate_fast(0.0, [10.0 + 1j, 0.0, 0.0], 0.0, None, None).status == (
        "nonfinite_input")
    with pytest.raises(InputError):
        alloc.allocate_fast(0.0, np.zeros(2), 0.0, None, None)
    with pytest.raises(InputError):
        alloc.allocate_fast(0.0, np.zeros(3), 0.0, np.zeros(3), np.zeros(4))


def test_solver_calls_are_bounded():
    """Each backend gets an iteration limit and, where the solver has a clock, a time limit."""
    daqp = RedundantAllocator(STAGE, PARAMS, backend="daqp", time_limit=0.002)._backend
    assert daqp._settings["iter_limit"] == DAQP_ITER_LIMIT
    assert daqp._settings["time_limit"] == 0.002
    osqp = RedundantAllocator(STAGE, PARAMS, backend="osqp", time_limit=0.002)._backend
    assert osqp._solver.settings.max_iter == OSQP_MAX_ITER
    assert osqp._solver.settings.time_limit == pytest.approx(0.002)
    prox = RedundantAllocator(STAGE, PARAMS, backend="qpsolvers:proxqp")._backend
    assert prox._settings["max_iter"] == PROXQP_MAX_ITER
    for name in ("qpsolvers:osqp", "qpsolvers:daqp"):
        settings = RedundantAllocator(STAGE, PARAMS, backend=name,
                                      time_limit=0.002)._backend._settings
        assert settings["time_limit"] == 0.002
    with pytest.raises(ValueError):
        RedundantAllocator(STAGE, PARAMS, backend="qpsolvers:proxqp",
                           solver_settings={"no_such_option": 1})
    with pytest.raises(ValueError):
        RedundantAllocator(STAGE, PARAMS, time_limit=-1.0)


def test_proxqp_on_absurd_data_returns_in_bounded_time():
    """The problem that once kept qpsolvers' ProxQP busy for 84 s now ends within seconds."""
    alloc = _allocator("qpsolvers:proxqp")
    t0 = time.perf_counter()
    res = alloc.allocate_fast(0.01, np.array([1e150, -3e150, 1e148]), 0.0, np.zeros(4),
                              np.zeros(4))
    assert time.perf_counter() - t0 < 5.0
    assert not res.found or _rows_hold(alloc.last_problem(), res.u)
    assert np.all(np.abs(res.u) <= UMAX + TOL)


def _hostile_step(rng: np.random.Generator):
    """A random bad request: crossing rows, NaN/inf, huge values, or several at once."""
    phi = float(rng.normal() * 1e-2)
    wrench = rng.normal(size=3) * [50.0, 50.0, 2.0]
    target = float(rng.normal() * 5.0)
    q = rng.uniform(-2e-3, 2e-3, 4)
    qd = rng.normal(size=4) * 1e-2
    for kind in rng.choice(7, size=int(rng.integers(1, 3)), replace=False):
        i = int(rng.integers(4))
        if kind == 0:  # a joint far past its stroke (crossing rows)
            q[i] = rng.choice([-1.0, 1.0]) * rng.uniform(STROKE, 0.2)
        elif kind == 1:  # too fast near a stop (rows beyond reach, or jointly infeasible)
            side = rng.choice([-1.0, 1.0])
            q[i] = side * rng.uniform(STROKE - 100e-6, STROKE)
            qd[i] = side * rng.uniform(0.01, 2.0)
        elif kind == 2:  # non-finite somewhere
            which = int(rng.integers(5))
            bad = rng.choice([np.nan, np.inf, -np.inf])
            if which == 0:
                q[i] = bad
            elif which == 1:
                qd[i] = bad
            elif which == 2:
                wrench[i % 3] = bad
            elif which == 3:
                phi = float(bad)
            else:
                target = float(bad)
        elif kind == 3:  # huge but finite requests
            wrench = wrench * 10.0 ** rng.uniform(3, 12)
            target = target * 10.0 ** rng.uniform(0, 9)
        elif kind == 4:  # huge joint readings
            q[i] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(0, 300)
            qd[i] = rng.normal() * 10.0 ** rng.uniform(0, 300)
        elif kind == 5:  # absurd rotation
            phi = float(rng.normal() * 10.0 ** rng.uniform(1, 12))
        else:  # near-singular pose (torque column of J vanishes at π/4)
            phi = math.pi / 4 + float(rng.normal() * 1e-12)
    return phi, wrench, target, q, qd


@pytest.mark.parametrize("backend", BACKENDS)
def test_hostile_loop_never_reports_a_violated_solution(backend):
    """200 seeded bad steps per backend: no found=True with a violated bound or row."""
    rng = np.random.default_rng(2005)
    alloc = _allocator(backend)
    found = 0
    statuses: dict[str, int] = {}
    for _ in range(200):
        phi, wrench, target, q, qd = _hostile_step(rng)
        t0 = time.perf_counter()
        res = alloc.allocate_fast(phi, wrench, target, q, qd)
        assert time.perf_counter() - t0 < 5.0
        problem = alloc.last_problem()
        statuses[res.status] = statuses.get(res.status, 0) + 1
        assert np.all(np.isfinite(res.u)) and np.all(np.abs(res.u) <= UMAX + TOL)
        if res.found:
            found += 1
            assert _rows_hold(problem, res.u), (res.u, problem.rows)
        else:
            assert_safe(res, problem)
    assert statuses.get("optimal", 0) == found
    assert len(statuses) >= 3  # the mix reaches several failure modes


def test_planner_with_an_absurd_time_budget_raises_quickly():
    """A 1 ns budget: TrajectoryInfeasible with reason "time_limit", within about one solve."""
    p0, p1 = TARGET, Pose2D()
    for kwargs in ({}, {"objective": "min_jerk", "duration": 0.3},
                   {"dynamics": PlantParams()}):
        planner = TrajectoryPlanner(STAGE, KinematicLimits(), time_limit=1e-9, **kwargs)
        t0 = time.perf_counter()
        with pytest.raises(TrajectoryInfeasible) as info:
            planner.plan(p0, p1)
        assert time.perf_counter() - t0 < 2.0
        diag = info.value.diagnostics
        assert diag["reason"] == "time_limit" and diag["iterations"] == 1
        assert diag["time_limit_s"] == 1e-9
    ok = TrajectoryPlanner(STAGE, KinematicLimits(), time_limit=10.0).plan(p0, p1)
    assert ok.duration == pytest.approx(0.07665, rel=1e-3)
