"""Closed-loop look-and-move alignment on the simulated stage, checked against its true state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt import AlignmentFailed, Pose2D, TrajectoryInfeasible
from visalign_opt.loop import Tolerance, align
from visalign_opt.scenarios import Scenario, build_setup, run_scenario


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
    assert result.final_true == d  # the last look reports the simulator's true state
    tact = result.tact
    assert math.isclose(tact["total"], sum(v for k, v in tact.items() if k != "total"))
    assert tact["motion"] > 0 and tact["capture"] >= 2 / 15 - 1e-9
    assert "aligned" in result.report()


def test_every_control_step_is_traced():
    """Traces hold one row per plant step (one control period apart); forces within ±200 N."""
    setup = build_setup(Scenario(), "qp4")
    result = align(setup.plant, setup.scene, setup.controller, setup.plan)
    tr = result.traces()
    assert tr is not None
    dt = setup.controller.dt
    assert tr.t.size == round(setup.plant.state.t / dt)
    assert np.allclose(np.diff(tr.t), dt, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(tr.u)) and np.max(np.abs(tr.u)) <= 200.0 + 1e-9
    # the reference is sampled at the same instants as the encoders: it ends at the target
    assert np.allclose(tr.q_ref[-1], result.cycles[-2].q_target, rtol=0, atol=1e-15)


def test_paper_recipe_aligns_but_slower():
    """The paper's recipe aligns the same worlds too, but slower.

    It runs to its own looser tolerance (4 µm per joint), ours to 1 µm / 5 µrad.
    """
    from visalign_opt.scenarios import random_scenarios
    from visalign_opt.worlds import paper_tolerance

    fast, slow = [], []
    for scenario in [Scenario(), *random_scenarios(3, seed=5)]:
        qp, _ = run_scenario(scenario, "qp4", final_hold=0.0)
        paper, _ = run_scenario(scenario, "pid3", final_hold=0.0, max_cycles=6,
                                tolerance=paper_tolerance())
        assert qp.success and paper.success
        assert paper.tact["motion"] >= 0.6 * paper.n_moves - 1e-9
        fast.append(qp.tact["total"])
        slow.append(paper.tact["total"])
    assert np.median(slow) > 2 * np.median(fast)


def test_relief_hold_leaves_little_internal_force():
    """After alignment the hold with relief leaves |nᵀf| ≤ 1 N (true plant value)."""
    result, m = run_scenario(Scenario(), "qp4")
    assert result.hold is not None
    assert abs(m["hold_final_internal_N"]) <= 1.0
    assert m["hold_drift_um"] < 0.5  # the relief moves no platform
    drift = result.hold.pose[-1] - result.hold.pose[0]  # the plant's true poses
    assert m["hold_drift_urad"] == pytest.approx(abs(drift[2]) * 1e6)
    assert m["hold_drift_urad"] < 2.0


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
    assert result.n_moves == 0 and setup.plant.state.pose == Pose2D()


def test_default_qp_controller_with_relief_is_left_as_it_was():
    """A QP controller with its per-move relief still aligns; align() leaves its settings alone."""
    from visalign_opt.control import RedundantQPController

    setup = build_setup(Scenario(), "qp4")
    ctrl = RedundantQPController(setup.stage, setup.params, relief=True)  # after every move
    before = (ctrl.relief, ctrl.settle_tolerance)
    result = align(setup.plant, setup.scene, ctrl, setup.plan, final_hold=0.2)
    assert result.success and all(c.settled for c in result.cycles if c.traces is not None)
    assert (ctrl.relief, ctrl.settle_tolerance) == before


def test_tolerance_validation():
    """Tolerances must be positive and larger than the measurement uncertainty."""
    with pytest.raises(ValueError):
        Tolerance(xy=0.0)
    with pytest.raises(ValueError):
        Tolerance(xy=1e-6, uncertainty_xy=1e-6)


def test_guard_band_accepts_only_inside_tolerance_less_uncertainty():
    """With a 1.5 µrad uncertainty, 4 µrad measured is rejected; 3 µrad is accepted."""
    tol = Tolerance(xy=1e-6, phi=5e-6, uncertainty_xy=0.2e-6, uncertainty_phi=1.5e-6)
    assert not tol.met(Pose2D(0.0, 0.0, 4e-6)) and tol.contains(Pose2D(0.0, 0.0, 4e-6))
    assert tol.met(Pose2D(0.7e-6, -0.7e-6, 3e-6))
    assert not tol.met(Pose2D(0.9e-6, 0.0, 0.0))


def test_cameras_with_another_pixel_pitch_are_detected_with_their_own_spec():
    """Two 8 µm/px cameras: the default detector uses each camera's spec, so every look is ok."""
    from visalign_opt.loop import default_detectors, measure_misalignment
    from visalign_opt.sim import Scene
    from visalign_opt.vision import Camera

    setup = build_setup(Scenario(), "qp4")
    cams = tuple(Camera(position=(x, 0.0), pixel_pitch=8e-6) for x in (-60e-3, 60e-3))
    scene = Scene(setup.stage, cameras=cams, panel_offset=Pose2D(40e-6, -25e-6, 1e-4),
                  noise_sigma=2.0, rng=3)
    assert [s.pixel_pitch for s in scene.specs] == [8e-6, 8e-6]
    capture = scene.capture(Pose2D())
    measured, detections = measure_misalignment(scene, capture.images,
                                                default_detectors(scene), Pose2D())
    assert all(d.status == "ok" for d in detections)
    truth = scene.true_misalignment(Pose2D())
    assert abs(measured.x - truth.x) < 0.3e-6 and abs(measured.y - truth.y) < 0.3e-6
    assert abs(measured.phi - truth.phi) < 10e-6
    result = align(setup.plant, scene, setup.controller, setup.plan, keep_images=False)
    assert result.success and all(d.status == "ok" for c in result.cycles for d in c.detections)


def test_target_beyond_the_usable_stroke_is_refused_before_the_move():
    """Inside the ±3 mm stroke but past the allocator's braking margin: refused, nothing moves."""
    setup = build_setup(Scenario("edge", dx=2.5e-3, dphi=6.3e-3), "qp4")
    ctrl = setup.controller
    assert ctrl.usable_stroke == pytest.approx(setup.stage.stroke - ctrl.allocator.stroke_margin)
    q = setup.stage.inverse(Pose2D(2.5e-3, 0.0, 6.3e-3))  # inside the full stroke
    assert ctrl.usable_stroke < np.max(np.abs(q)) < setup.stage.stroke
    result = align(setup.plant, setup.scene, ctrl, setup.plan)
    assert result.reason == "stroke" and not result.success and result.n_moves == 0
    assert "usable stroke" in result.message and "U by" in result.message
    assert setup.plant.state.pose == Pose2D()


def test_a_plan_that_ends_beyond_the_usable_stroke_is_refused_by_the_controller():
    """A plan ending inside the stroke but past its braking margin: reason stroke, no move."""
    from visalign_opt.control.trajectory import quintic_trajectory

    setup = build_setup(Scenario(), "qp4")

    def overshooting_plan(stage, p0, p1):
        return quintic_trajectory(stage, p0, Pose2D(2.97e-3, 0.0, 0.0), duration=0.1)

    result = align(setup.plant, setup.scene, setup.controller, overshooting_plan)
    assert result.reason == "stroke" and not result.success
    assert "usable stroke" in result.message
    assert setup.plant.state.pose == Pose2D()
