"""The settle's dither decay, judged on the simulator's true pose after the hold.

On a Karnopp–Stribeck world of the friction family (stiff limbs, carriages ±30 % apart,
asymmetric guides) the settle's dither rocks the platform a few µrad in rotation; when it
decays within 6 ms the carriages stop at once and leave the platform 4-7 µrad from where the
servo held it, after every correction, so the loop runs out of looks. The default 12 ms decay
(eight half periods at 330 Hz) lands it; the same world with the former 6 ms is the control,
so the test can fail.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from visalign_opt.control.controllers.relief import ReliefOptions
from visalign_opt.metrics import metrics
from visalign_opt.scenarios import (
    TUNING,
    align_setup,
    build_setup,
    make_controller,
    random_scenarios,
)

#: a commissioned perturbed world of the friction family (Karnopp–Stribeck guides ×1.95,
#: limbs ×1.4) whose corrections a 6 ms decay leaves off
WORLD = random_scenarios(859, 0, perturbed=True, friction_family=True)[858]


def _align(settle_decay: float | None) -> dict:
    """Align ``WORLD`` with the qp4 recipe; its metrics (``None``: the default decay)."""
    setup = build_setup(WORLD, "qp4")
    if settle_decay is not None:
        controller = make_controller("qp4", setup.stage, setup.params, TUNING.dt,
                                     preload=WORLD.qp_preload,
                                     relief_options=ReliefOptions(settle_decay=settle_decay))
        setup = replace(setup, controller=controller)
    return metrics(align_setup(setup), setup)


@pytest.fixture(scope="module")
def runs() -> dict[str, dict]:
    return {"default": _align(None), "6 ms": _align(0.006)}


def test_the_world_is_a_stick_slip_one() -> None:
    assert WORLD.friction.law == "stribeck" and WORLD.commissioned
    assert ReliefOptions().settle_decay == pytest.approx(0.012)


def test_a_6_ms_decay_runs_out_of_looks(runs: dict) -> None:
    """The control: the corrections end 3-7 µrad off; the loop gives up after five."""
    m = runs["6 ms"]
    assert not m["success"] and m["cycles"] == 5
    assert not m["true_within_tolerance"]


def test_the_default_decay_lands_the_true_pose(runs: dict) -> None:
    m = runs["default"]
    assert m["success"] and m["cycles"] <= 2
    assert m["true_within_tolerance"]
    assert abs(m["residual_phi_urad"]) < 4.0 and m["residual_xy_um"] < 1.0
