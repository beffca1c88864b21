"""Commissioning: a known rotation measures the stage size; its model aligns in one move.

The calibrated model aligns a large rotation in one move where the drawing's needs a second.
The references are the simulator's true stage (``Scenario.h_scale``) and the true platform's
rotation between the two ends, which the calibration never reads.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from visalign_opt import paper_stage
from visalign_opt.exceptions import CalibrationError, ParameterError
from visalign_opt.loop import commissioning
from visalign_opt.loop.commissioning import StageSizeCalibration, calibrate_stage_size
from visalign_opt.scenarios import Scenario, build_setup, commission, run_scenario

PAPER_H = paper_stage().paper_h  # the drawing's size [m]

#: a machine 0.2 % larger than its drawing, with a base-point error and more friction, as
#: delivered (not yet commissioned)
MACHINE = Scenario("big", dx=300e-6, dy=-200e-6, dphi=8.5e-3, h_scale=1.002,
                   base_offset_u=20e-6, friction_scale=1.2, seed=3, commissioned=False)


def test_a_known_rotation_measures_the_true_stage_size(monkeypatch):
    plate = replace(MACHINE, dx=0.0, dy=0.0, dphi=0.0)
    setup = build_setup(plate, "qp4")
    start = setup.plant.state.encoders.copy()
    ends = []  # the simulator's true rotation where each move ended (the looks see it)
    track = commissioning.track

    def spied(plant, *args, **kwargs):
        run = track(plant, *args, **kwargs)
        ends.append(plant.state.pose.phi)
        return run

    monkeypatch.setattr(commissioning, "track", spied)
    cal = calibrate_stage_size(setup.plant, setup.scene, setup.controller, setup.plan,
                               rotation=20e-3, looks=6)
    assert cal.h_scale == pytest.approx(MACHINE.h_scale, abs=1e-4)  # 0.2 % seen to 0.01 %
    # the ratio the cameras measure is the true platform's: with the base-point error it is
    # 1.00193, not the stage's 1.002; the cameras' noise is all that stands between
    true_ratio = cal.rotation_model / (ends[0] - ends[1])
    assert abs(cal.h_scale - true_ratio) < 5 * cal.uncertainty + 1e-5
    assert cal.rotation_model == pytest.approx(40e-3, rel=1e-3)
    assert abs(setup.plant.state.encoders - start).max() < 1e-6  # left where it started
    model = cal.calibrated(setup.controller.stage)
    assert model.paper_h == pytest.approx(PAPER_H * cal.h_scale)


def test_the_commissioned_model_aligns_a_large_rotation_in_one_move():
    drawing, m0 = run_scenario(MACHINE, "qp4")
    commissioned, m1 = run_scenario(replace(MACHINE, commissioned=True), "qp4")
    # the drawing's model leaves Δφ·Δh/h ≈ 17 µrad after the first move: a second one
    assert drawing.cycles[1].true is not None and abs(drawing.cycles[1].true.phi) > 10e-6
    assert m0["cycles"] == 2 and m1["cycles"] == 1
    assert commissioned.success and m1["true_within_tolerance"]
    assert commission(MACHINE) == pytest.approx(MACHINE.h_scale, abs=1e-4)
    # our recipes position by the calibration; the paper's keeps its datasheet model
    for name in ("qp4", "qp3", "pid4"):
        assert build_setup(replace(MACHINE, commissioned=True), name).stage.paper_h == \
            pytest.approx(PAPER_H * commission(MACHINE), rel=1e-12)
    assert build_setup(replace(MACHINE, commissioned=True), "pid3").stage.paper_h == PAPER_H


def test_a_commissioned_machine_builds_its_planner_before_the_first_panel():
    from visalign_opt.pose import Pose2D
    from visalign_opt.setup import recipes

    machine = replace(MACHINE, commissioned=True, h_scale=1.0013)  # a size no test built
    setup = build_setup(machine, "qp4")
    built = recipes._planner.cache_info().misses
    move = setup.plan(setup.stage, Pose2D(), Pose2D(20e-6, -10e-6, 30e-6))
    # the first panel's plan found this machine's planner built (no new build) ...
    assert recipes._planner.cache_info().misses == built
    # ... and is the plan of a planner built for it there and then (planning is history-free)
    dynamics = setup.params if machine.plan_to_force_limits else None
    fresh = recipes._planner.__wrapped__(dynamics, (setup.stage.paper_h, setup.stage.stroke))
    again = fresh.plan(Pose2D(), Pose2D(20e-6, -10e-6, 30e-6))
    assert move.duration == again.duration
    tau = np.linspace(0.0, move.duration, 7)
    assert np.array_equal([move.sample(t).qd for t in tau], [again.sample(t).qd for t in tau])


def test_a_machine_is_commissioned_unless_told_otherwise():
    machine = replace(MACHINE, commissioned=True)
    assert Scenario().commissioned and Scenario(**{
        k: v for k, v in MACHINE.to_dict().items() if k != "commissioned"}) == machine
    assert build_setup(machine, "qp4").stage.paper_h != PAPER_H
    assert build_setup(MACHINE, "qp4").stage.paper_h == PAPER_H


def test_commissioning_refuses_what_it_cannot_do():
    setup = build_setup(Scenario(dx=0.0, dy=0.0, dphi=0.0), "qp4")
    for bad in (dict(rotation=0.0), dict(rotation=0.06), dict(looks=0), dict(plan=None)):
        args = dict(plant=setup.plant, rig=setup.scene, controller=setup.controller,
                    plan=setup.plan) | bad
        with pytest.raises(ParameterError):
            calibrate_stage_size(**args)
    # at 30 mrad the marks move 1.8 mm: the 1 mm ring is cut by the 2.4 mm half field
    far = build_setup(Scenario(dx=0.0, dy=0.0, dphi=0.0), "qp4")
    with pytest.raises(CalibrationError, match="marks lost"):
        calibrate_stage_size(far.plant, far.scene, far.controller, far.plan, rotation=0.03)
    with pytest.raises(ParameterError, match="commissioned"):
        Scenario(commissioned="yes")
    with pytest.raises(ParameterError):
        commission("big")


def test_the_calibrated_model_of_a_general_stage_scales_its_limbs():
    cal = StageSizeCalibration(1.001, 0.04, 0.04 / 1.001, 1e-6, 6)
    general = paper_stage().perturbed(axis_offsets=[1e-5, 0, 0, 0])
    assert general.paper_h is None
    scaled = cal.calibrated(general)
    ref = general.perturbed(h_scale=1.001)
    assert (scaled.inverse([1e-4, 0.0, 5e-3]) == ref.inverse([1e-4, 0.0, 5e-3])).all()
