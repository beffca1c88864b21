"""Named worlds: the paper's (Figs. 14-15) and the families where a fourth axis may pay.

:func:`paper_world` is the world whose physics explains the paper's second cycle;
:func:`paper_tolerance` the tolerance its Fig. 14 implies. :data:`FAMILIES` are the
families of worlds that ask where a fourth axis pays (payload, backlash, process force, drive
failure, geometry errors), each with the recipes it compares. All build on
:class:`~visalign_opt.scenarios.Scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ._validate import MAX_SEED, count, integer
from .exceptions import ParameterError
from .loop import JointTolerance
from .params import PlantParams
from .pose import Pose2D
from .scenarios import (
    CONTROLLERS,
    FIG14_PHI,
    ControllerRecipe,
    Scenario,
    random_scenarios,
    scene_cameras,
)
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
#: the paper's Fig. 14: the IK (U, V, W) of the measured correction at the start and after
#: cycle 1 [µm], the figures the paper's world reproduces
PAPER_IK_START_UM = (132.4, -592.6, -1367.6)
PAPER_IK_AFTER_1_UM = (-73.4, -3.5, 66.5)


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



@dataclass(frozen=True)
class Family:
    """A family of worlds that asks where a fourth axis pays, and the recipes it compares.

    Attributes:
        name: the family's key in :data:`FAMILIES`.
        question: what it measures, one line.
        variants: one scenario per condition (its name labels the rows); each is run on the
            Fig. 14 start and on random misalignments (:func:`family_worlds`).
        recipes: the recipes compared (names of :data:`~visalign_opt.scenarios.CONTROLLERS`
            or :class:`~visalign_opt.scenarios.ControllerRecipe` objects).
    """

    name: str
    question: str
    variants: tuple[Scenario, ...]
    recipes: tuple[str | ControllerRecipe, ...] = tuple(CONTROLLERS)


def _failed(base: str, axis: str) -> ControllerRecipe:
    """``base``'s recipe with the drive of ``axis`` failed (reported: the controller knows)."""
    chosen = CONTROLLERS[base]
    lost = (*(chosen.unpowered or ()), axis)
    return replace(chosen, name=f"{base} {axis} failed", axes=4 - len(lost), unpowered=lost,
                   description=f"{chosen.description}; the {axis} drive failed")


#: platform + mask + payload of the heavy family [kg]
HEAVY_PLATFORM = 30.0
#: the families of ``experiments/fourth_axis.py`` and ``visalign compare --family``
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("payload", f"a {HEAVY_PLATFORM:g} kg platform, moves planned to the drives' force "
           "limits: minimum-time move and tact, 4 vs 3 axes",
           (Scenario(f"{HEAVY_PLATFORM:g} kg, force-limited plans",
                     payload_mass=HEAVY_PLATFORM - PlantParams().platform_mass,
                     plan_to_force_limits=True),
            Scenario("8 kg, force-limited plans", plan_to_force_limits=True))),
    Family("backlash", "backlash 1-3 µm per limb: the 4-axis QP with a 30 N preload that "
           "takes up the play, without it, and the 3-axis stage that cannot preload",
           tuple(Scenario(f"backlash {b:g} µm{', preload 30 N' if pre else ''}",
                          backlash=b * 1e-6, qp_preload=30.0 if pre else 0.0)
                 for b in (1.0, 2.0, 3.0) for pre in (True, False))),
    Family("process force", "an unmodelled force on the platform during and after the move "
           "(a drag or contact, a 50 Hz ripple): final residual and peak error in the hold",
           (Scenario("20 N drag along x", process_force=(20.0, 0.0, 0.0)),
            Scenario("20 N drag along y", process_force=(0.0, 20.0, 0.0)),
            Scenario("2 N ripple along x, 50 Hz", process_force=(2.0, 0.0, 0.0),
                     process_ripple_hz=50.0),
            Scenario("20 N ripple along x, 50 Hz", process_force=(20.0, 0.0, 0.0),
                     process_ripple_hz=50.0))),
    Family("drive failure", "one drive fails between two panels of a sequence and reports its "
           "fault: the 4-axis stage goes on with three, the 3-axis one has two left",
           (Scenario("one drive failed"),),
           ("qp4", _failed("qp4", "V"), _failed("qp4", "U"), _failed("qp4", "X"),
            _failed("pid4", "V"), _failed("qp3", "V"))),
    Family("geometry", "geometric errors of the stage (base point, size): internal force "
           "during the moves and after the hold",
           (Scenario("U base +20 µm", base_offset_u=20e-6),
            Scenario("U base +50 µm, h +0.3 %", base_offset_u=50e-6, h_scale=1.003),
            Scenario("U base +100 µm", base_offset_u=100e-6),
            Scenario("h +0.1 %", h_scale=1.001))),
)}


def family_worlds(family: Family, n_random: int, seed: int = 0) -> list[Scenario]:
    """Every variant of ``family`` on the Fig. 14 start and ``n_random`` random misalignments.

    The random worlds take their misalignment and camera seed from
    :func:`~visalign_opt.scenarios.random_scenarios` (not its geometry or friction errors:
    the variant says those); each world is named ``variant / world``.
    """
    if not isinstance(family, Family):
        raise ParameterError(f"family must be a Family, got {type(family).__name__}",
                             name="family")
    draws = random_scenarios(count(n_random, "n_random", minimum=0, maximum=10**6),
                             integer(seed, "seed", minimum=0, maximum=MAX_SEED))
    out = []
    for variant in family.variants:
        out.append(replace(variant, name=f"{variant.name} / fig14"))
        for d in draws:
            out.append(replace(variant, name=f"{variant.name} / {d.name}", dx=d.dx, dy=d.dy,
                               dphi=d.dphi, seed=d.seed))
    return out


__all__ = ["FAMILIES", "HEAVY_PLATFORM", "PAPER_CAMERA_SCALE", "PAPER_IK_AFTER_1_UM",
           "PAPER_IK_START_UM", "PAPER_MARKS_OFFSET_Y", "Family", "family_worlds",
           "paper_measurement", "paper_tolerance", "paper_world"]
