"""The QP controller with one drive failed: the rotation dither lands it, and is off at rest.

Judged on the simulator's true state: the platform's true pose after the post-alignment hold
against the pose that aligns the panel (the scene's ground truth), and the encoders and true
pose of a delayed plant whose failed carriage is unpowered (dragged through its limb).
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np
import pytest

from visalign_opt import paper_stage
from visalign_opt.control import RedundantQPController
from visalign_opt.control.controllers.relief import Phase, ReliefOptions
from visalign_opt.control.reference import HoldReference, PoseQuintic
from visalign_opt.exceptions import ParameterError
from visalign_opt.loop import track
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.scenarios import (
    CONTROLLERS,
    TUNING,
    ControllerRecipe,
    align_setup,
    build_setup,
    random_scenarios,
)
from visalign_opt.sim import CommandDelay, StagePlant

STAGE = paper_stage()
COUNT = 1e-7  # one encoder count [m]


def _recipe(drive: str, dither: bool) -> ControllerRecipe:
    factory = partial(CONTROLLERS["qp3"].controller, failed_drive_dither=dither)
    return ControllerRecipe(f"qp3-{drive}", "QP with a failed drive", 3, factory,
                            unpowered=(drive,))


def _true_residual(world: int, drive: str, dither: bool) -> np.ndarray | None:
    """True pose − aligning pose after the hold [m, m, rad] of a seeded world; None: failed."""
    scenario = random_scenarios(world + 1, 0)[world]
    setup = build_setup(replace(scenario, name=f"{scenario.name}c", commissioned=True),
                        _recipe(drive, dither))
    result = align_setup(setup)
    if not result.success:
        return None
    assert result.hold is not None
    goal = setup.scene.target_pose
    return result.hold.pose[-1] - np.array([goal.x, goal.y, goal.phi])


@pytest.mark.parametrize(("world", "drive"), [(5, "X"), (1, "U")])
def test_failed_drive_stage_lands_in_tolerance_where_it_did_not_without_the_dither(world, drive):
    """Aligned, the true pose after the hold within 1 µm and 5 µrad; without: outside."""
    tol = TUNING.tolerance

    def within(off: np.ndarray | None) -> bool:
        return off is not None and np.hypot(off[0], off[1]) <= tol.xy and abs(off[2]) <= tol.phi

    assert within(_true_residual(world, drive, dither=True))
    assert not within(_true_residual(world, drive, dither=False))


def _x_failed_stage():
    """A delayed plant with X unpowered and its QP controller (X failed)."""
    params = PlantParams(powered=(True, True, True, False))
    plant = CommandDelay(StagePlant(STAGE, params), 1)
    return plant, RedundantQPController(STAGE, params, failed=("X",))


def test_dither_ends_and_nothing_moves_at_rest_after_the_exit():
    """After a 20 µrad step: the phase reaches done, and from then on no encoder moves."""
    plant, ctrl = _x_failed_stage()
    goal = Pose2D(0.0, 0.0, 20e-6)
    phases: list[Phase] = []
    run = track(plant, ctrl, PoseQuintic(STAGE, Pose2D(), goal, 5e-3), dt=ctrl.dt,
                timeout=0.3, stop_when_done=False, on_step=lambda _k: phases.append(ctrl.phase))
    tr = run.traces
    done = np.array([p == Phase.DONE for p in phases])
    assert done[-1] and np.all(done[np.argmax(done):])  # done once, for good
    settle = np.array([p == Phase.SETTLE for p in phases])
    assert np.ptp(tr.u[settle, 0]) > 20.0  # the dither ran before the exit (U pushes ±2 × 21 N)
    after = np.flatnonzero(done)[0] + round(ctrl._rest_window / ctrl.dt)
    assert np.all(tr.encoders[after:] == tr.encoders[after])  # not one count of motion
    drift = np.abs(tr.pose[after:] - tr.pose[after]) * np.array([1.0, 1.0, STAGE.paper_h])
    assert np.max(drift) <= COUNT


@pytest.mark.parametrize("hold", [True, False])
def test_the_hold_after_alignment_runs_without_the_dither(hold):
    """A hold (relief asked) leaves every encoder still; the same move without it dithers."""
    plant, ctrl = _x_failed_stage()
    track(plant, ctrl, PoseQuintic(STAGE, Pose2D(), Pose2D(0.0, 0.0, 20e-6), 5e-3), dt=ctrl.dt,
          timeout=0.3)
    run = track(plant, ctrl, HoldReference(STAGE, ctrl.pose_estimate), dt=ctrl.dt, timeout=0.2,
                stop_when_done=False, relief=hold)
    enc = run.traces.encoders
    moved = np.max(np.abs(enc - enc[0]))
    if hold:
        assert moved == 0.0
    else:  # the dither shakes the platform by far more than a count
        assert moved > 10 * COUNT


@pytest.mark.parametrize("frequency", [1e-3, 3000.0])
def test_a_dither_period_outside_2_to_1000_control_periods_is_refused(frequency):
    """Below 4 Hz or above half the 4 kHz sampling rate: a ParameterError naming it."""
    with pytest.raises(ParameterError, match="failed-drive dither"):
        RedundantQPController(STAGE, failed=("X",),
                              relief_options=ReliefOptions(frequency=frequency))


def test_a_moving_floor_above_the_dither_is_refused_where_it_is_used() -> None:
    """The failed-drive dither decays to ``moving_floor``: at or above its amplitude, refused.

    A 4-axis controller has no such dither, and takes the same weak options.
    """
    weak = ReliefOptions(amplitude=0.15, floor=0.1, relief_amplitude=1.0)  # moving_floor 0.2
    RedundantQPController(paper_stage(), relief_options=weak)
    with pytest.raises(ParameterError, match="moving_floor"):
        RedundantQPController(paper_stage(), failed=[0], relief_options=weak)
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ParameterError):
            ReliefOptions(moving_floor=bad)
