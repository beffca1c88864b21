"""Property-based fuzzing of control/ and the loop functions: library error, fault or finite result.

The allocator, the controllers, the trajectory limits and planner, and ``track`` /
``run_from_rest`` / ``hold_pose`` meet the same contract as the rest of the API (see
:mod:`fuzzing`). One distinction is the controllers' own: a wrong *type* handed to
``step(t, encoders)`` is the caller's error and raises, while a non-finite or out-of-range
*value* (a sensor's) is a fault whose valid result is the safe stop, zero force with ``fault``
set.
"""

from __future__ import annotations

import numpy as np
import pytest
from fuzzing import (
    FEW,
    bad_array,
    bad_dtype_array,
    nonfinite_array,
    not_finite_real,
    not_positive,
    not_real,
    outcome,
    refused,
    wrong_shape_array,
)
from hypothesis import given
from hypothesis import strategies as st

from visalign_opt import InputError, ParameterError, Pose2D, paper_stage
from visalign_opt.control.allocation import RedundantAllocator, allocate
from visalign_opt.control.controllers import FourAxisPID, RedundantQPController, ThreeAxisPID
from visalign_opt.control.reference import HoldReference
from visalign_opt.control.trajectory import KinematicLimits, TrajectoryPlanner, quintic_trajectory
from visalign_opt.loop import hold_pose, run_from_rest, track
from visalign_opt.params import PlantParams
from visalign_opt.sim.plant import StagePlant

STAGE = paper_stage()
PARAMS = PlantParams()
BACKENDS = ("daqp", "osqp", "active-set")
ALLOCATORS = {b: RedundantAllocator(STAGE, PARAMS, backend=b) for b in BACKENDS}
CONTROLLERS = {cls.__name__: cls(STAGE, PARAMS, 1e-3)
               for cls in (RedundantQPController, FourAxisPID, ThreeAxisPID)}
HOLD = HoldReference(STAGE, Pose2D())
PLANNER = TrajectoryPlanner(STAGE, KinematicLimits())
RAGGED = [1.0, [2.0], 3.0]

#: encoders of a wrong type or shape (not a sensor value): never a (4,) float array
wrong_encoders = st.one_of(not_real.filter(lambda v: not isinstance(v, list)),
                           bad_dtype_array((4,)), wrong_shape_array(lambda s: s == (4,)),
                           st.just(RAGGED))
#: times that are not a real number at all (a caller's error)
wrong_time = not_real
#: durations beyond a sensible move: longer than an hour
too_long = st.floats(3600.5, 1e300)


def _fresh(name: str):
    ctrl = CONTROLLERS[name]
    ctrl.reset(HOLD, np.zeros(4))
    return ctrl


# -- allocation ------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_ragged_wrench_and_joints_are_an_input_error(backend):
    """A ragged list is refused before numpy sees it, for the wrench and for q, qd."""
    alloc = ALLOCATORS[backend]
    with pytest.raises(InputError, match="wrench"):
        alloc.allocate(Pose2D(), RAGGED)
    with pytest.raises(InputError, match="q"):
        alloc.allocate(Pose2D(), [1.0, 0.0, 0.0], q=[1.0, [2.0], 3.0, 4.0], qd=np.zeros(4))
    with pytest.raises(InputError, match="qd"):
        alloc.allocate(Pose2D(), [1.0, 0.0, 0.0], q=np.zeros(4), qd=RAGGED)


@FEW
@given(backend=st.sampled_from(BACKENDS), wrench=bad_array((3,)), q=bad_array((4,)),
       target=not_finite_real)
def test_allocate_refuses_bad_arguments(backend, wrench, q, target):
    """allocate() refuses bad wrenches, joints and internal targets with a library error."""
    alloc = ALLOCATORS[backend]
    refused(lambda: alloc.allocate(Pose2D(), wrench))
    if q is not None:
        refused(lambda: alloc.allocate(Pose2D(), [1.0, 0.0, 0.0], q=q, qd=np.zeros(4)))
    refused(lambda: alloc.allocate(Pose2D(), [1.0, 0.0, 0.0], internal_target=target))
    refused(lambda: allocate(STAGE, Pose2D(), wrench))


@pytest.mark.parametrize("failed", [9, 1.5, None, b"X", {"X": 1}, ("Q",), (0, 1), "UV", (True,)])
def test_failed_actuators_are_a_parameter_error(failed):
    """failed= must be a sequence of one index or name: a bare int is refused, not a TypeError."""
    with pytest.raises(ParameterError) as info:
        RedundantAllocator(STAGE, PARAMS, failed=failed)
    assert info.value.name == "failed"


# -- controllers -----------------------------------------------------------------------------------
@FEW
@given(name=st.sampled_from(sorted(CONTROLLERS)), t=wrong_time, encoders=wrong_encoders)
def test_step_refuses_wrong_types(name, t, encoders):
    """A time that is not a real number, or readings not a (4,) real array, raise."""
    ctrl = _fresh(name)
    err = refused(lambda: ctrl.step(t, np.zeros(4)))
    assert isinstance(err, ParameterError)
    err = refused(lambda: ctrl.step(0.001, encoders))
    assert isinstance(err, InputError)
    assert ctrl.fault is None  # a caller's error is not a fault


@FEW
@given(name=st.sampled_from(sorted(CONTROLLERS)), t=wrong_time)
def test_wrong_types_raise_in_the_fault_state_too(name, t):
    """After a fault the safe stop continues, but a wrong type still raises."""
    ctrl = _fresh(name)
    ctrl.step(0.001, np.full(4, np.nan))
    assert ctrl.fault is not None
    refused(lambda: ctrl.step(t, np.zeros(4)))
    refused(lambda: ctrl.step(0.002, "abc"))
    u, _ = outcome(lambda: ctrl.step(0.002, np.zeros(4)))
    assert np.array_equal(u, np.zeros(4))


@FEW
@given(name=st.sampled_from(sorted(CONTROLLERS)),
       reading=st.one_of(nonfinite_array((4,)), st.floats(0.01, 1e300).map(
           lambda v: np.array([v, 0.0, 0.0, 0.0]))),
       t=st.sampled_from([np.nan, np.inf, -np.inf, np.float64("nan")]))
def test_bad_values_are_a_fault_with_zero_force(name, reading, t):
    """Non-finite or out-of-stroke readings and a non-finite time: zero force, fault set."""
    for call in (lambda c: c.step(0.001, reading), lambda c: c.step(t, np.zeros(4))):
        ctrl = _fresh(name)
        u, err = outcome(lambda c=ctrl, f=call: f(c))
        assert err is None and np.array_equal(u, np.zeros(4)) and ctrl.fault is not None


@FEW
@given(name=st.sampled_from(sorted(CONTROLLERS)), t=st.one_of(
    st.floats(0.0, 10.0), st.integers(0, 10), st.just(np.float32(0.5)), st.just(np.array(0.5))))
def test_any_real_time_is_a_step(name, t):
    """Python and numpy ints, floats and 0-d arrays are times: a finite force, no fault."""
    ctrl = _fresh(name)
    u, err = outcome(lambda: ctrl.step(t, np.zeros(4)))
    assert err is None and u.shape == (4,) and ctrl.fault is None


@FEW
@given(cls=st.sampled_from([RedundantQPController, FourAxisPID, ThreeAxisPID]),
       dt=not_positive, window=not_positive)
def test_controller_constructors_refuse_bad_periods(cls, dt, window):
    """The period dt and the rest window must be finite numbers > 0."""
    refused(lambda: cls(STAGE, PARAMS, dt))
    refused(lambda: cls(STAGE, PARAMS, 2.5e-4, rest_window=window))


# -- trajectories ----------------------------------------------------------------------------------
@FEW
@given(field=st.sampled_from(["velocity", "acceleration", "jerk"]),
       bad=st.one_of(not_positive, st.just(b"1"), st.just(object())))
def test_kinematic_limits_are_finite_positive_numbers(field, bad):
    """Strings, bools, bytes, complex, huge ints and objects are a ParameterError."""
    err = refused(lambda: KinematicLimits(**{field: bad}))
    if not isinstance(bad, list):
        assert isinstance(err, ParameterError)


def test_kinematic_limits_per_joint():
    """Four values are per joint; a wrong length or a bad entry is refused."""
    lim = KinematicLimits(velocity=[0.01, 0.02, 0.03, 0.04], acceleration=np.float32(1.0))
    assert lim.velocity.tolist() == [0.01, 0.02, 0.03, 0.04]
    assert lim.acceleration.dtype == float and lim.acceleration.shape == (4,)
    refused(lambda: KinematicLimits(velocity=[0.05] * 3))
    refused(lambda: KinematicLimits(velocity=[0.05, 0.05, 0.05, -1.0]))
    refused(lambda: KinematicLimits(jerk=np.array([1.0, 2.0, 3.0, 1j])))


@FEW
@given(duration=st.one_of(not_positive, too_long))
def test_durations_are_bounded(duration):
    """quintic_trajectory and plan take a duration in (0, 3600] s, else ParameterError."""
    p1 = Pose2D(1e-4, 0.0, 0.0)
    if duration is not None:
        err = refused(lambda: quintic_trajectory(STAGE, Pose2D(), p1, duration))
        assert isinstance(err, ParameterError)
        err = refused(lambda: PLANNER.plan(Pose2D(), p1, duration=duration))
        assert isinstance(err, ParameterError)
        refused(lambda: PLANNER.plan(Pose2D(), Pose2D(), duration=duration))  # no move
        refused(lambda: TrajectoryPlanner(STAGE, KinematicLimits(), duration=duration))


def test_the_issue_cases_of_the_trajectories():
    """quintic_trajectory(duration=1e12) and plan(duration=nan, -1, 0, '1.0') are refused."""
    p1 = Pose2D(1e-4, 0.0, 0.0)
    with pytest.raises(ParameterError, match="duration"):
        quintic_trajectory(STAGE, Pose2D(), p1, 1e12)
    for bad in (np.nan, -1.0, 0.0, "1.0"):
        with pytest.raises(ParameterError, match="duration"):
            PLANNER.plan(Pose2D(), p1, duration=bad)
    assert quintic_trajectory(STAGE, Pose2D(), p1, 3600.0).duration == 3600.0


# -- loop functions --------------------------------------------------------------------------------
@FEW
@given(dt=not_positive, span=st.one_of(not_finite_real, st.floats(max_value=-1e-9)))
def test_loop_functions_refuse_bad_periods_and_spans(dt, span):
    """track, run_from_rest and hold_pose refuse bad dt, timeout, t_end and duration."""
    plant, ctrl = StagePlant(), FourAxisPID(STAGE, PARAMS, 1e-3)
    if dt is not None:
        refused(lambda: track(plant, ctrl, HOLD, dt=dt, timeout=0.01))
        refused(lambda: run_from_rest(plant, ctrl, HOLD, 0.01, dt=dt))
    refused(lambda: track(plant, ctrl, HOLD, dt=1e-3, timeout=span))
    refused(lambda: run_from_rest(plant, ctrl, HOLD, span))
    refused(lambda: hold_pose(plant, ctrl, Pose2D(), dt=1e-3, duration=span))
