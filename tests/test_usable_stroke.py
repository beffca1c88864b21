"""One usable stroke for the planner, the references and the controller.

The redundant controller keeps a braking margin from the hard stops: its ``usable_stroke``
is ±(3 mm − 60 µm). A move to 2.95 mm is inside the hard stroke but beyond that; given the
controller's usable stroke, the planner, :func:`quintic_trajectory` and
:class:`HoldReference` refuse it themselves, with the StrokeError the controller's ``reset``
would raise, so the move is refused once, by the first to see it.
"""

from __future__ import annotations

import numpy as np
import pytest

from visalign_opt.control.controllers import FourAxisPID, RedundantQPController
from visalign_opt.control.reference import HoldReference
from visalign_opt.control.trajectory import (
    KinematicLimits,
    TrajectoryPlanner,
    fastest_quintic,
    quintic_trajectory,
)
from visalign_opt.exceptions import (
    ParameterError,
    StrokeError,
    StrokeInfeasible,
    TrajectoryInfeasible,
)
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.stage import paper_stage

STAGE = paper_stage()
CTRL = RedundantQPController(STAGE, PlantParams())
EDGE = CTRL.usable_stroke
BEYOND = Pose2D(2.95e-3, 0.0, 0.0)  # U = 2.95 mm: inside ±3 mm, past the braking margin
INSIDE = Pose2D(2.90e-3, 0.0, 0.0)


def _joint_u(pose: Pose2D) -> float:
    return float(STAGE.inverse(pose)[0])


def test_the_move_lies_between_the_usable_and_the_hard_stroke():
    """The case itself: the controller's stroke is the hard one minus its margin."""
    assert EDGE == pytest.approx(STAGE.stroke - CTRL.allocator.stroke_margin)
    assert EDGE < abs(_joint_u(BEYOND)) < STAGE.stroke
    assert abs(_joint_u(INSIDE)) < EDGE


def test_without_the_usable_stroke_the_plan_passes_and_reset_refuses():
    """Today's two strokes: the plan is made, the controller refuses it at reset."""
    plan = quintic_trajectory(STAGE, Pose2D(), BEYOND, 0.2)
    with pytest.raises(StrokeError, match="usable stroke"):
        CTRL.reset(plan, np.zeros(4))


@pytest.mark.parametrize("make", [
    lambda s: TrajectoryPlanner(STAGE, KinematicLimits(), stroke=s).plan(Pose2D(), BEYOND),
    lambda s: quintic_trajectory(STAGE, Pose2D(), BEYOND, 0.2, stroke=s),
    lambda s: fastest_quintic(STAGE, Pose2D(), BEYOND, KinematicLimits(), stroke=s),
], ids=["planner", "quintic", "fastest_quintic"])
def test_planners_given_the_usable_stroke_refuse_the_move_as_reset_would(make):
    """The planner refuses first, with the controller's error: the joints, limit, excess."""
    with pytest.raises(StrokeError) as planned:
        make(EDGE)
    with pytest.raises(StrokeError) as at_reset:
        CTRL.reset(quintic_trajectory(STAGE, Pose2D(), BEYOND, 0.2), np.zeros(4))
    assert isinstance(planned.value, TrajectoryInfeasible)  # still the planner's failure
    assert isinstance(planned.value, StrokeInfeasible)
    q = STAGE.inverse(BEYOND)
    beyond = tuple(n for n, qi in zip(STAGE.names, q, strict=True) if abs(qi) > EDGE)
    assert planned.value.joints == at_reset.value.joints == beyond
    assert planned.value.limit == pytest.approx(at_reset.value.limit)
    assert planned.value.excess[0] == pytest.approx(abs(_joint_u(BEYOND)) - EDGE, rel=1e-9)
    assert "usable stroke" in str(planned.value)


def test_a_hold_given_the_usable_stroke_refuses_the_pose():
    """HoldReference refuses the pose itself; inside the stroke it is accepted by reset."""
    with pytest.raises(StrokeError, match="usable stroke"):
        HoldReference(STAGE, BEYOND, stroke=EDGE)
    CTRL.reset(HoldReference(STAGE, INSIDE, stroke=EDGE), STAGE.inverse(INSIDE))


def test_a_move_inside_the_usable_stroke_passes_planner_and_reset():
    """One stroke: what the planner accepts, the controller accepts."""
    plan = TrajectoryPlanner(STAGE, KinematicLimits(), stroke=EDGE).plan(Pose2D(), INSIDE)
    CTRL.reset(plan, np.zeros(4))
    assert CTRL.reference is plan


def test_a_start_beyond_the_usable_stroke_may_move_back_inside():
    """Only the goal is held to the usable stroke: a stage pushed past it can come back."""
    plan = quintic_trajectory(STAGE, BEYOND, INSIDE, 0.2, stroke=EDGE)
    assert plan.q1[0] == pytest.approx(_joint_u(INSIDE))


def test_the_joint_pid_usable_stroke_is_the_hard_stroke():
    """A controller without a braking margin: its usable stroke admits the move."""
    pid = FourAxisPID(STAGE, PlantParams())
    plan = quintic_trajectory(STAGE, Pose2D(), BEYOND, 0.2, stroke=pid.usable_stroke)
    pid.reset(plan, np.zeros(4))


@pytest.mark.parametrize("stroke", [0.0, -1e-3, 3.5e-3, float("nan"), "3e-3", True])
def test_a_usable_stroke_outside_the_hard_stroke_is_refused(stroke):
    """The usable stroke is in (0, stage.stroke]: anything else is a ParameterError."""
    with pytest.raises(ParameterError):
        TrajectoryPlanner(STAGE, KinematicLimits(), stroke=stroke)
    with pytest.raises(ParameterError):
        HoldReference(STAGE, Pose2D(), stroke=stroke)
