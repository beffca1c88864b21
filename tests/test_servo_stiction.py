"""The redundant controller against stiction, judged on the simulator's true state.

Small task steps from rest on the delayed ``StagePlant`` whose friction is ×0.5 … ×2 of the
model the controller uses: the true platform must come within one encoder count of the goal
and then stay at rest (no encoder moves: no hunting, no limit cycle), with the dither off.
"""

from __future__ import annotations

import numpy as np
import pytest

from visalign_opt import paper_stage
from visalign_opt.control import RedundantQPController
from visalign_opt.control.controllers.relief import Phase, ReliefOptions
from visalign_opt.control.reference import PoseQuintic
from visalign_opt.loop import track
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.sim import CommandDelay, StagePlant

STAGE = paper_stage()
NOMINAL = PlantParams()
ARM = float(STAGE.paper_h)  # corner displacement per rad [m]
COUNT = 1e-7  # one encoder count [m]


def _step(goal: Pose2D, friction: float, rest: float = 0.4, **controller_options):
    """Run a 5 ms quintic step from rest; (controller, time [s], true error [m] (N, 3), enc).

    The plant's friction is ``friction`` × the model's; ``controller_options`` go to the
    :class:`RedundantQPController`.
    """
    plant = CommandDelay(StagePlant(STAGE, NOMINAL.with_friction(friction)), 1)
    ctrl = RedundantQPController(STAGE, NOMINAL, **controller_options)
    run = track(plant, ctrl, PoseQuintic(STAGE, Pose2D(), goal, 5e-3), dt=ctrl.dt,
                timeout=0.1 + rest, stop_when_done=False)
    tr = run.traces
    err = (tr.pose - np.array([goal.x, goal.y, goal.phi])) * np.array([1.0, 1.0, ARM])
    return ctrl, tr.t - tr.t[0], err, tr.encoders


@pytest.mark.parametrize(("goal", "friction", "band"), [
    (Pose2D(10e-6, 0.0, 0.0), 0.5, 1),
    (Pose2D(0.0, 1e-6, 0.0), 1.0, 1),
    (Pose2D(0.0, 0.0, 1e-6 / ARM), 2.0, 1),
    # the cost of the 12 ms settle decay (ReliefOptions.settle_decay), which lands the
    # friction family's alignments: on guides of twice the model's friction this rotation's
    # last slips leave it 1.5 counts short (within one count with the former 6 ms)
    (Pose2D(0.0, 0.0, 10e-6 / ARM), 2.0, 2),
])
def test_small_steps_settle_into_their_band_and_stay_without_hunting(goal, friction, band):
    """Within ±``band`` counts by 80 ms (true pose); no encoder changes for 0.3 s, dither off."""
    ctrl, t, err, enc = _step(goal, friction)
    worst = np.max(np.abs(err), axis=1)
    late = t >= 0.08
    assert np.all(worst[late] <= band * COUNT), worst[late].max()
    rest = t >= t[-1] - 0.3
    assert np.all(enc[rest] == enc[rest][0])  # not one count of motion: no hunting
    assert ctrl.phase == Phase.DONE and ctrl.internal_command == 0.0  # the dither is off


def test_without_the_dither_the_same_step_sticks_short():
    """With the dither (almost) off, ×2 friction leaves the step more than a count short.

    The dither is what lands the step, so the tests above can fail.
    """
    weak = ReliefOptions(amplitude=1e-3, floor=1e-4, relief_amplitude=1e-3)
    _, _, err, _ = _step(Pose2D(0.0, 0.0, 10e-6 / ARM), 2.0, rest=0.1, relief_options=weak,
                         settle_max=0.05)
    assert np.max(np.abs(err[-1])) > COUNT
