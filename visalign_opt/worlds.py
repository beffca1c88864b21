"""Named worlds: the paper's (Figs. 14-15) and the families where a fourth axis may pay.

:func:`paper_world` is the world whose physics explains the paper's second cycle;
:func:`paper_tolerance` the tolerance its Fig. 14 implies. Both build on
:class:`~visalign_opt.scenarios.Scenario`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .loop import JointTolerance
from .pose import Pose2D
from .scenarios import FIG14_PHI, Scenario, scene_cameras
from .stage import paper_stage

#: the paper's world: the marks' midpoint lies this far (y) from the platform's rotation
#: centre [m] — with the paper's midpoint misalignment the −8.2 mrad turn about the centre then
#: leaves Δx ≈ +Δφ·8.5 mm ≈ −70 µm and no Δy (the paper's (U − W)/2 after cycle 1, V ≈ 0);
#: 9.15 mm because the lens error below adds +4.4 µm in x (fitted: see paper_world)
PAPER_MARKS_OFFSET_Y = 9.15e-3
#: the paper's world: the lenses' true object-side pixel pitch relative to the datasheet's
#: (10 µm from "FOV 6.4 × 4.8 mm"): every offset the uncalibrated cameras measure is 0.59 % short,
#: so the −8.2 mrad turn is under-corrected by ≈ −48 µrad, the paper's (U + W)/2 ≈ −3.45 µm
#: after cycle 1 (a magnification tolerance of ±1 % is common for such lenses)
PAPER_CAMERA_SCALE = 1.0059


def paper_measurement(scenario: Scenario) -> Pose2D:
    """What the paper's recipe measures at home in ``scenario``, without noise or detection.

    The true mark centres seen through the true cameras and converted back with the
    datasheet ones, then the paper's eqs. 1-5.
    """
    from .stage import misalignment_paper

    datasheet, true_cameras = scene_cameras(scenario)
    home = scenario.marks

    def measured(points: np.ndarray) -> np.ndarray:
        return np.array([d.to_stage(t.to_pixel(p))
                         for d, t, p in zip(datasheet, true_cameras, points, strict=True)])
    return misalignment_paper(measured(scenario.misalignment.apply(home)), measured(home))


def paper_world(seed: int = 0) -> Scenario:
    """The paper's Fig. 14 world, whose physics explains its second cycle (DESIGN §8b).

    The panel lies so that the paper's recipe *measures* its Fig. 14 start (Δx 750 µm,
    Δy 25 µm, Δφ = ``FIG14_PHI``, IK (132.4, −592.6, −1367.6) µm), with:

    - the marks' midpoint ``PAPER_MARKS_OFFSET_Y`` off the rotation centre (the paper's
      eqs. 1-5 rotate about the midpoint, the stage turns about its centre) and
    - cameras whose true pitch is ``PAPER_CAMERA_SCALE`` × the datasheet's;

    together they leave the recipe's cycle 1 at about IK (−73.4, −3.5, 66.5) µm, the paper's.
    Friction is the model's (×1): the second cycle's V reference (≈ −4 µm over 0.6 s,
    ≈ 12 µm/s peak) is far below the 0.1 mm/s Stribeck velocity, and the joint PID's V sticks
    and slips as in Fig. 15. Stage geometry is nominal; ``seed`` draws the camera noise.

    The true correction (about the rotation centre) is found by a fixed-point iteration on
    :func:`paper_measurement` (it converges like 0.6 %ⁿ).
    """
    goal = np.array([750e-6, 25e-6, FIG14_PHI])
    world = Scenario("paper", marks_offset=(0.0, PAPER_MARKS_OFFSET_Y),
                     camera_scale=PAPER_CAMERA_SCALE, seed=seed)
    x = goal.copy()
    for _ in range(20):
        world = replace(world, dx=float(x[0]), dy=float(x[1]), dphi=float(x[2]))
        m = paper_measurement(world)
        x += goal - np.array([m.x, m.y, m.phi])
    return world


def paper_tolerance() -> JointTolerance:
    """The paper's tolerance as its Fig. 14 implies it: every active joint within 4 µm.

    The paper judged the misalignment per joint ("the misalignments in U-axis and W-axis are
    still over the tolerance" at (−73.4, −3.5, 66.5) µm), so V's 3.5 µm was inside it:
    4 µm is the tightest round figure that says so.
    """
    return JointTolerance(joint=4e-6, stage=paper_stage())


__all__ = ["PAPER_CAMERA_SCALE", "PAPER_MARKS_OFFSET_Y", "paper_measurement", "paper_tolerance",
           "paper_world"]
