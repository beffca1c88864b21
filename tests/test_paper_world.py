"""The paper's world: its start measured on rendered frames, its errors, Figs. 14 and 15."""

from __future__ import annotations

import numpy as np
import pytest

from visalign_opt import paper_stage
from visalign_opt.exceptions import ParameterError
from visalign_opt.loop import JointTolerance, align, default_detectors, measure_misalignment
from visalign_opt.pose import Pose2D
from visalign_opt.scenarios import TUNING, Scenario, build_setup, run_scenario
from visalign_opt.stick_slip import stick_slip
from visalign_opt.worlds import (
    PAPER_CAMERA_SCALE,
    PAPER_IK_AFTER_1_UM,
    PAPER_IK_START_UM,
    PAPER_MARKS_OFFSET_Y,
    paper_tolerance,
    paper_world,
)


def _look(scenario: Scenario, recipe: str, fit: str) -> Pose2D:
    """The correction measured at home on rendered frames, by ``recipe``'s cameras."""
    setup = build_setup(scenario, recipe)
    capture = setup.scene.capture(Pose2D())
    measured, _ = measure_misalignment(setup.scene, capture.images,
                                       default_detectors(setup.scene), Pose2D(), fit=fit)
    return measured


def test_recipe_measures_the_papers_start_on_rendered_frames():
    """Detected on frames of the true cameras, the recipe's IK is the paper's start (±0.5 µm)."""
    q = paper_stage().inverse(_look(paper_world(), "pid3", "paper"), check=False) * 1e6
    assert np.allclose(q[:3], PAPER_IK_START_UM, atol=0.5)


def test_midpoint_fit_misses_the_turn_about_the_centre():
    """Midpoint vs rigid fit on the same frames differ by −Δφ·d_y in x, as the geometry says."""
    world = Scenario(marks_offset=(0.0, PAPER_MARKS_OFFSET_Y))
    paper, rigid = _look(world, "qp4", "paper"), _look(world, "qp4", "rigid")
    assert rigid.x == pytest.approx(world.dx, abs=0.2e-6)  # the rigid fit is the truth
    assert paper.x - rigid.x == pytest.approx(-world.dphi * PAPER_MARKS_OFFSET_Y, abs=0.5e-6)
    assert abs(paper.y - rigid.y) < 0.5e-6 and paper.phi == pytest.approx(rigid.phi, abs=2e-6)
    centred = Scenario()  # marks' midpoint on the rotation centre: the two fits agree
    assert _look(centred, "qp4", "paper").x == pytest.approx(
        _look(centred, "qp4", "rigid").x, abs=0.2e-6)


def test_datasheet_cameras_measure_short_by_the_scale():
    """Through the datasheet pitch every offset, so the turn, is short by 1/camera_scale."""
    world = Scenario(camera_scale=PAPER_CAMERA_SCALE)
    calibrated, datasheet = _look(world, "qp4", "rigid"), _look(world, "pid3", "rigid")
    assert calibrated.phi == pytest.approx(world.dphi, abs=3e-6)
    assert datasheet.phi == pytest.approx(world.dphi / PAPER_CAMERA_SCALE, abs=3e-6)
    assert abs(datasheet.phi - calibrated.phi) > 40e-6


def test_true_cameras_must_match_the_calibrated_shape():
    from visalign_opt.sim.scene import Scene
    from visalign_opt.vision import Camera

    cams = (Camera((-0.06, 0.0)), Camera((0.06, 0.0)))
    with pytest.raises(ParameterError, match="image shape"):
        Scene(cameras=cams, true_cameras=tuple(Camera(c.position, shape=(100, 100))
                                               for c in cams))
    with pytest.raises(ParameterError, match="true_cameras"):
        Scene(cameras=cams, true_cameras=cams[:1])


def test_paper_fit_needs_two_cameras_and_a_known_name():
    setup = build_setup(Scenario(), "qp4")
    for fit, match in (("midpoint", "fit must be one of"), (3, "fit must be one of")):
        with pytest.raises(ParameterError, match=match):
            align(setup.plant, setup.scene, setup.controller, setup.plan, fit=fit)


def test_joint_tolerance_judges_the_ik_of_the_correction():
    stage = paper_stage()
    tol = JointTolerance(joint=4e-6, stage=stage)
    for d in (Pose2D(-3e-6, 0.0, 0.0), Pose2D(0.0, 0.0, -46e-6), Pose2D(1e-6, -1e-6, 20e-6)):
        inside = bool(np.all(np.abs(stage.inverse(d, check=False)[:3]) <= 4e-6))
        assert tol.met(d) is inside and tol.contains(d) is inside
    assert not tol.met(Pose2D(-70e-6, 0.0, 0.0))
    assert tol.phi == pytest.approx(2 * 4e-6 / 0.15)
    with pytest.raises(ParameterError, match="stage"):
        JointTolerance(joint=4e-6)
    with pytest.raises(ParameterError, match="axes"):
        JointTolerance(joint=4e-6, stage=stage, axes=(5,))


def test_recipe_needs_two_cycles_and_sticks_in_v_ours_one_move():
    """Figs. 14-15 on the paper's world; ours in one move, several times faster.

    The recipe's cycle 1 leaves the paper's IK (±5 µm), a second cycle aligns it, and V
    sticks and slips in cycle 2. Ours aligns in one move, its true residual after the hold
    in tolerance.
    """
    world = paper_world()
    recipe, _ = run_scenario(world, "pid3", tolerance=paper_tolerance())
    assert recipe.success and recipe.n_moves == 2
    after = paper_stage().inverse(recipe.cycles[1].measured, check=False)[:3] * 1e6
    assert np.allclose(after, PAPER_IK_AFTER_1_UM, atol=5.0)
    tr = recipe.cycles[1].traces
    v = stick_slip(tr.t, tr.q_ref[:, 1], tr.encoders[:, 1])
    assert len(v.sticks) >= 3 and v.stick_time > 0.3 * v.duration and v.largest_jump >= 2e-7
    ours, _ = run_scenario(world, "qp4")
    assert ours.success and ours.n_moves == 1
    assert TUNING.tolerance.contains(ours.final_true)
    assert recipe.tact["total"] > 4 * ours.tact["total"]


def test_stick_slip_finds_a_staircase_and_not_a_ramp():
    """A staircase encoder under a ramp: each step is a stick, each riser a slip."""
    t = np.arange(0.0, 0.2, 2.5e-4)
    ref = -20e-6 * t  # −4 µm over 0.2 s
    stairs = np.floor(ref / 1e-6) * 1e-6  # 1 µm risers every 50 ms
    found = stick_slip(t, ref, stairs)
    assert len(found.sticks) == 4 and all(b - a > 0.045 for a, b in found.sticks)
    assert found.jumps and all(j == pytest.approx(-1e-6) for j in found.jumps)
    assert found.peak_error == pytest.approx(1e-6, rel=0.01)
    smooth = stick_slip(t, ref, np.round(ref / 1e-7) * 1e-7)  # follows to the count
    assert smooth.sticks == () and smooth.jumps == ()
    at_rest = stick_slip(t, np.zeros_like(t), np.zeros_like(t))  # no reference motion
    assert at_rest.sticks == ()


def test_stick_slip_rejects_bad_traces():
    from visalign_opt.exceptions import InputError

    t = np.arange(5) * 1e-3
    with pytest.raises(InputError):
        stick_slip(t, np.zeros(4), np.zeros(5))
    with pytest.raises(InputError, match="increasing"):
        stick_slip(t[::-1], np.zeros(5), np.zeros(5))
    with pytest.raises(InputError):
        stick_slip(t, np.full(5, np.nan), np.zeros(5))
    with pytest.raises(ParameterError):
        stick_slip(t, np.zeros(5), np.zeros(5), min_stick=0.0)
