"""Property-based fuzzing of the typed arguments: an object of the wrong type is refused by name.

Where an entry expects a Stage, PlantParams, KinematicLimits, Pose2D or a reference, any other
value (None, a dict, a string, a number, an object of another library class) must give a
:class:`~visalign_opt.exceptions.ParameterError` or :class:`InputError` naming the argument,
never the AttributeError of its first attribute; a time that is not a finite number and a
sample count that is not a positive integer likewise. Valid but unusual inputs (empty point
and pose arrays, object arrays of plain numbers) are accepted, and a failed allocation holds
no NaN (see :mod:`fuzzing` for the contract).
"""

from __future__ import annotations

import numpy as np
import pytest
from fuzzing import FEW, nonfinite, outcome, refused
from hypothesis import given
from hypothesis import strategies as st

from visalign_opt import InputError, ParameterError, Pose2D, paper_stage
from visalign_opt.control.allocation import RedundantAllocator, allocate
from visalign_opt.control.controllers import FourAxisPID, RedundantQPController, ThreeAxisPID
from visalign_opt.control.reference import HoldReference, PoseQuintic
from visalign_opt.control.trajectory import (
    KinematicLimits,
    TrajectoryPlanner,
    fastest_quintic,
    kinematic_bound,
    quintic_trajectory,
)
from visalign_opt.params import PlantParams
from visalign_opt.vision import Camera

STAGE = paper_stage()
PARAMS = PlantParams()
LIMITS = KinematicLimits()
GOAL = Pose2D(1e-4, 0.0, 0.0)
CONTROLLERS = (RedundantQPController, FourAxisPID, ThreeAxisPID)

#: library objects of every expected type (one of them is wrong for any slot)
LIBRARY = (STAGE, PARAMS, LIMITS, GOAL, HoldReference(STAGE), Camera())


def not_a(*types: type) -> st.SearchStrategy[object]:
    """Values that are not an instance of ``types``: None, containers, text, numbers, others."""
    return st.one_of(
        st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=4),
        st.binary(max_size=3), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
        st.lists(st.floats(), max_size=3), st.sampled_from(LIBRARY),
    ).filter(lambda v: not isinstance(v, types))


def _typed_error(fn) -> None:
    err = refused(fn)
    assert isinstance(err, ParameterError | InputError), type(err).__name__


# -- objects of the wrong type ---------------------------------------------------------------------
@FEW
@given(stage=not_a(type(STAGE)), params=not_a(PlantParams, type(None)),
       cls=st.sampled_from(CONTROLLERS))
def test_controllers_refuse_a_wrong_stage_or_params(stage, params, cls):
    """The three controllers: a stage or params of another type is a ParameterError."""
    _typed_error(lambda: cls(stage, PARAMS))
    _typed_error(lambda: cls(STAGE, params))


@FEW
@given(stage=not_a(type(STAGE)), params=not_a(PlantParams, type(None)))
def test_the_allocator_refuses_a_wrong_stage_or_params(stage, params):
    """RedundantAllocator and allocate(): the same for their stage and params."""
    _typed_error(lambda: RedundantAllocator(stage, PARAMS))
    _typed_error(lambda: RedundantAllocator(STAGE, params))
    _typed_error(lambda: allocate(stage, Pose2D(), [1.0, 0.0, 0.0]))
    _typed_error(lambda: allocate(STAGE, Pose2D(), [1.0, 0.0, 0.0], params=params))


@FEW
@given(stage=not_a(type(STAGE)), pose=not_a(Pose2D), limits=not_a(KinematicLimits))
def test_trajectories_refuse_wrong_stage_ends_and_limits(stage, pose, limits):
    """quintic_trajectory, fastest_quintic, kinematic_bound and the planner."""
    _typed_error(lambda: quintic_trajectory(stage, Pose2D(), GOAL))
    _typed_error(lambda: quintic_trajectory(STAGE, pose, GOAL))
    _typed_error(lambda: quintic_trajectory(STAGE, Pose2D(), pose))
    _typed_error(lambda: fastest_quintic(stage, Pose2D(), GOAL, LIMITS))
    _typed_error(lambda: fastest_quintic(STAGE, Pose2D(), GOAL, limits))
    _typed_error(lambda: kinematic_bound(stage, Pose2D(), GOAL, LIMITS))
    _typed_error(lambda: kinematic_bound(STAGE, Pose2D(), GOAL, limits))
    _typed_error(lambda: TrajectoryPlanner(stage, LIMITS))
    _typed_error(lambda: TrajectoryPlanner(STAGE, limits))


@FEW
@given(stage=not_a(type(STAGE)), pose=not_a(Pose2D, type(None)))
def test_references_refuse_a_wrong_stage_or_pose(stage, pose):
    """HoldReference and PoseQuintic."""
    _typed_error(lambda: HoldReference(stage, Pose2D()))
    _typed_error(lambda: HoldReference(STAGE, pose))
    _typed_error(lambda: PoseQuintic(stage, Pose2D(), GOAL, 0.1))
    _typed_error(lambda: PoseQuintic(STAGE, pose if pose is not None else {}, GOAL, 0.1))


@FEW
@given(reference=not_a(HoldReference, PoseQuintic), cls=st.sampled_from(CONTROLLERS))
def test_reset_refuses_what_is_not_a_reference(reference, cls):
    """controller.reset(reference, ...): anything without duration and sample(t)."""
    ctrl = cls(STAGE, PARAMS, 1e-3)
    _typed_error(lambda: ctrl.reset(reference, np.zeros(4)))


# -- times and counts -----------------------------------------------------------------------------
not_a_time = st.one_of(not_a(int, float), st.sampled_from([np.nan, np.inf, -np.inf]))


@FEW
@given(t=not_a_time, cls=st.sampled_from(CONTROLLERS))
def test_a_time_that_is_not_a_finite_number_is_refused(t, cls):
    """Trajectory.sample, the references' sample and controller.reset / finished."""
    traj = quintic_trajectory(STAGE, Pose2D(), GOAL, 0.1)
    _typed_error(lambda: traj.sample(t))
    _typed_error(lambda: HoldReference(STAGE).sample(t))
    _typed_error(lambda: PoseQuintic(STAGE, Pose2D(), GOAL, 0.1).sample(t))
    ctrl = cls(STAGE, PARAMS, 1e-3)
    _typed_error(lambda: ctrl.reset(traj, np.zeros(4), t))
    ctrl.reset(traj, np.zeros(4))
    _typed_error(lambda: ctrl.finished(t))


@FEW
@given(n=st.one_of(not_a(int), st.integers(max_value=0), st.integers(min_value=10**7 + 1)))
def test_closure_drift_refuses_a_sample_count_that_is_not_a_positive_integer(n):
    """n_samples: an integer in [1, 10⁷] (not a float, a bool, negative or huge)."""
    traj = quintic_trajectory(STAGE, Pose2D(), GOAL, 0.1)
    _typed_error(lambda: traj.closure_drift(n))


def test_closure_drift_of_a_valid_count_is_the_paper_stage_closure():
    """The quintic keeps U + W = V + X on the paper stage: its drift is rounding only."""
    traj = quintic_trajectory(STAGE, Pose2D(), Pose2D(1e-3, 5e-4, 2e-3), 0.1)
    assert 0.0 <= traj.closure_drift(1) <= 1e-15
    assert traj.closure_drift(np.int64(11)) <= 1e-15


# -- valid unusual inputs -------------------------------------------------------------------------
@pytest.mark.parametrize(("call", "shape"), [
    (lambda e: Pose2D(1e-3, 0.0, 0.1).apply(e((0, 2))), (0, 2)),
    (lambda e: Camera().to_stage(e((0, 2))), (0, 2)),
    (lambda e: Camera().to_pixel(e((0, 2))), (0, 2)),
    (lambda e: STAGE.inverse(e((0, 3))), (0, 4)),
    (lambda e: STAGE.stroke_excess(e((0, 4))), (0, 4)),
])
def test_empty_point_and_pose_arrays_give_empty_results(call, shape):
    """No points in, no points out, of the right width (numpy's convention)."""
    out, err = outcome(lambda: call(np.zeros))
    assert err is None and out.shape == shape


@FEW
@given(points=st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)), min_size=1,
                       max_size=5))
def test_object_arrays_of_plain_numbers_are_accepted(points):
    """An object-dtype array of floats maps as the float array does."""
    pose = Pose2D(1e-3, -2e-3, 0.3)
    as_float = np.array(points, dtype=float)
    np.testing.assert_array_equal(pose.apply(as_float.astype(object)), pose.apply(as_float))
    q = np.array([1e-4, -1e-4, 1e-4, -1e-4])
    assert STAGE.forward(q.astype(object)) == STAGE.forward(q)


def test_object_arrays_holding_other_things_are_refused():
    """Objects that are not plain numbers (None, strings, bools) stay refused."""
    for bad in ([1e-4, None, 0.0], [1e-4, "0", 0.0], [1e-4, True, 0.0]):
        with pytest.raises(InputError):
            STAGE.inverse(np.array(bad, dtype=object))


# -- failure results ------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["daqp", "osqp", "active-set"])
def test_a_failed_allocation_holds_no_nan(backend):
    """Joints 0.1 m past the stroke (contradictory rows), lenient mode: finite numbers or None.

    The residual and internal force are those of the safe command actually returned,
    recomputed here from the stage's Jacobian and internal mode.
    """
    alloc = RedundantAllocator(STAGE, PARAMS, backend=backend)
    q = np.array([0.103, 0.0, -0.103, 0.0])
    wrench = np.array([20.0, 0.0, 0.0])
    result = alloc.allocate(Pose2D(), wrench, q=q, qd=np.zeros(4))
    assert not result.found and result.status == "contradictory_rows"
    assert nonfinite(result) is None
    jac, n = STAGE.jacobian(Pose2D()), STAGE.internal_mode(Pose2D())
    np.testing.assert_allclose(result.wrench_residual, jac.T @ result.u - wrench, atol=1e-9)
    assert result.internal_force == pytest.approx(float(n @ result.u), abs=1e-9)


def test_a_nonfinite_request_gives_none_not_nan():
    """allocate_fast (the controllers' path, which does not raise): NaN in, None out.

    A NaN wrench leaves no residual (None) and the zero command's internal force 0; a NaN
    rotation leaves neither.
    """
    alloc = RedundantAllocator(STAGE, PARAMS)
    result = alloc.allocate_fast(0.0, np.array([np.nan, 0.0, 0.0]), 0.0, None, None)
    assert not result.found and result.status == "nonfinite_input"
    assert result.wrench_residual is None and result.internal_force == 0.0
    assert nonfinite(result) is None
    result = alloc.allocate_fast(np.nan, np.ones(3), 0.0, None, None)
    assert result.wrench_residual is None and result.internal_force is None
    assert np.array_equal(result.u, np.zeros(4))
