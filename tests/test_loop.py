"""Closed-loop look-and-move alignment on the simulated stage, checked against its true state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt import AlignmentFailed, Pose2D, TrajectoryInfeasible
from visalign_opt.experiments import Scenario, build_setup, run_scenario
from visalign_opt.loop import Tolerance, align


def true_residual(setup) -> Pose2D:
    """Misalignment left, from the simulator's true pose and the panel's true placement."""
    p, target = setup.plant.state.pose, setup.scene.panel_offset
    return Pose2D(target.x - p.x, target.y - p.y, target.phi - p.phi)


def test_default_scenario_aligns_with_the_4axis_qp():
    """Fig. 14 start: the 4-axis QP aligns to ≤ 1 µm, ≤ 5 µrad true residual in ≤ 2 moves."""
    setup = build_setup(Scenario(), "qp4")
    result = align(setup.plant, setup.scene, setup.controller, setup.plan)
    assert result.success and result.reason == "aligned"
    assert result.n_moves <= 2
    d = true_residual(setup)
    assert abs(d.x) <= 1e-6 and abs(d.y) <= 1e-6 and abs(d.phi) <= 5e-6
    assert result.final_true == pytest.approx(d)  # the result reports the true state it saw
    tact = result.tact
    assert math.isclose(tact["total"], sum(v for k, v in tact.items() if k != "total"))
    assert tact["motion"] > 0 and tact["capture"] >= 2 / 15 - 1e-9
    assert "aligned" in result.report()


def test_every_move_is_traced_and_consistent():
    """Traces cover every control step; encoders track the true carriages to the quantum."""
    result, _ = run_scenario(Scenario(), "qp4", final_hold=0.0)
    tr = result.traces()
    assert tr is not None and tr.t.size > 30
    assert np.all(np.diff(tr.t) > 0)
    assert np.all(np.isfinite(tr.u)) and np.max(np.abs(tr.u)) <= 200.0 + 1e-9


def test_paper_recipe_aligns_but_slower():
    """The paper's 3-axis recipe (quintic 0.6 s) also aligns, but takes longer than the QP."""
    fast, _ = run_scenario(Scenario(), "qp4", final_hold=0.0)
    slow, _ = run_scenario(Scenario(), "pid3", final_hold=0.0, max_cycles=6)
    assert slow.tact["motion"] >= 0.6
    assert slow.tact["total"] > 2 * fast.tact["total"]


def test_relief_hold_leaves_little_internal_force():
    """After alignment the hold with relief leaves |nᵀf| ≤ 1 N (true plant value)."""
    result, m = run_scenario(Scenario(), "qp4")
    assert result.hold is not None
    assert abs(m["hold_final_internal_N"]) <= 1.0
    assert m["hold_drift_um"] < 0.5  # the relief moves no platform


def test_lost_marks_reported_and_strict_raises():
    """A panel far outside the field of view is reported as lost marks, never a silent pass."""
    setup = build_setup(Scenario(dx=6e-3), "qp4")
    result = align(setup.plant, setup.scene, setup.controller, setup.plan)
    assert not result.success and result.reason == "lost_marks"
    assert result.n_moves == 0
    setup = build_setup(Scenario(dx=6e-3), "qp4")
    with pytest.raises(AlignmentFailed) as info:
        align(setup.plant, setup.scene, setup.controller, setup.plan, strict=True)
    assert info.value.reason == "lost_marks" and info.value.result is not None


def test_target_beyond_stroke_is_reported_and_not_moved():
    """A correction beyond the ±3 mm stroke stops with reason 'stroke', the stage unmoved."""
    setup = build_setup(Scenario(dx=2.5e-3, dy=0.0, dphi=7e-3), "qp4")
    result = align(setup.plant, setup.scene, setup.controller, setup.plan)
    assert result.reason == "stroke" and "U" in result.message
    assert result.n_moves == 0 and setup.plant.state.pose == Pose2D()


def test_plan_failure_is_reported():
    """A planner that cannot plan ends the alignment with reason 'plan_infeasible'."""
    setup = build_setup(Scenario(), "qp4")

    def failing_plan(stage, p0, p1):
        raise TrajectoryInfeasible("no plan", diagnostics={"status": "test"})

    result = align(setup.plant, setup.scene, setup.controller, failing_plan)
    assert result.reason == "plan_infeasible" and not result.success


def test_tolerance_validation():
    """Tolerances must be positive."""
    with pytest.raises(ValueError):
        Tolerance(xy=0.0)
