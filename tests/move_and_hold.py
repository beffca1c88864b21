"""A short move and a hold with relief on the plain plant: the C step's checks drive it.

``move_and_hold(controller, delay, dt)``: a 20 ms quintic from home to a small goal, then a
hold there with the relief proper, on a :class:`StagePlant` with the controller's delay.
``controller`` is anything with the ``Controller`` protocol (a recorder or a shadow
wrapping the Python controller).
"""

from __future__ import annotations

from visalign_opt import Pose2D, paper_stage
from visalign_opt.control.reference import HoldReference
from visalign_opt.control.trajectory import quintic_trajectory
from visalign_opt.loop import track
from visalign_opt.params import PlantParams
from visalign_opt.sim.delay import CommandDelay
from visalign_opt.sim.plant import StagePlant

#: the goal of the move [m, m, rad]
GOAL = Pose2D(20e-6, -5e-6, 3e-5)


def move_and_hold(controller: object, delay: int, dt: float) -> None:
    """Run the move (0.2 s at most) and the hold (0.15 s) with ``controller``."""
    stage = paper_stage()
    plant: object = StagePlant(stage, PlantParams())
    if delay:
        plant = CommandDelay(plant, delay)
    track(plant, controller, quintic_trajectory(stage, Pose2D(), GOAL, duration=0.02), dt=dt,
          timeout=0.2)
    track(plant, controller, HoldReference(stage, GOAL), dt=dt, timeout=0.15, relief=True)
