"""The trim after the relief proper, judged on the simulator's true pose and on the C step.

On a Karnopp–Stribeck world of the friction family (carriages ±30 % apart, asymmetric
guides) the relief's sweep drags the platform out of tolerance; the trim settles it again.
The same world without the trim (``trims=0``) is the control, so the test can fail.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from visalign_opt.control import RedundantQPController
from visalign_opt.control.controllers.relief import ReliefOptions
from visalign_opt.exceptions import ParameterError
from visalign_opt.export import VectorRecorder, build, export_controller
from visalign_opt.export.build import HARNESS
from visalign_opt.metrics import metrics
from visalign_opt.scenarios import align_setup, build_setup, random_scenarios

#: a commissioned perturbed world of the friction family whose hold the sweep drags off
WORLD = random_scenarios(48, 0, perturbed=True, friction_family=True)[47]
MOVE, SETTLE, RELIEF, DONE = 1, 2, 3, 4


def _hold(trims: int) -> tuple[dict, list[int], object, object]:
    """Align ``WORLD`` with ``trims``; (metrics, the phase codes in order, controller, vectors)."""
    setup = build_setup(WORLD, "qp4")
    setup.controller.trims = trims
    recorder = VectorRecorder(setup.controller)
    result = align_setup(replace(setup, controller=recorder))
    codes = recorder.vectors.codes
    changes = [c for i, c in enumerate(codes) if i == 0 or c != codes[i - 1]]
    return metrics(result, setup), changes, setup.controller, recorder.vectors


@pytest.fixture(scope="module")
def runs() -> dict[int, tuple]:
    return {trims: _hold(trims) for trims in (0, 1)}


def test_the_sweep_drags_this_world_out_of_tolerance_without_a_trim(runs: dict) -> None:
    """The control: the relief alone leaves the true rotation beyond 5 µrad."""
    assert WORLD.friction.law == "stribeck" and WORLD.commissioned
    m, changes, _, _ = runs[0]
    assert m["success"] and not m["true_within_tolerance"]
    assert abs(m["residual_phi_urad"]) > 5.0
    assert changes[-3:] == [SETTLE, RELIEF, DONE]  # the hold: settle, relief, done


def test_the_trim_lands_the_true_pose(runs: dict) -> None:
    """With the trim the hold settles again after the relief and the true residual is in."""
    m, changes, _, _ = runs[1]
    assert changes[-5:] == [SETTLE, RELIEF, SETTLE, RELIEF, DONE]  # relief, then one trim
    assert m["true_within_tolerance"]
    assert abs(m["residual_phi_urad"]) < 4.5 and m["residual_xy_um"] < 1.0
    assert abs(m["hold_final_internal_N"]) < 5.0  # a trim may lock some force (the trade)


def test_the_trim_replays_exactly_on_the_c_step(runs: dict, tmp_path: Path) -> None:
    """The recorded alignment with its trim: the C step gives the same phases and forces."""
    _, _, controller, vectors = runs[1]
    folder = export_controller(controller, tmp_path, vectors=vectors)
    build(folder)
    proc = subprocess.run([f"./{HARNESS}", "vectors.txt"], cwd=folder, capture_output=True,
                          text=True, check=False)
    report = json.loads(proc.stdout)
    assert proc.returncode == 0, proc.stderr
    assert report["steps"] == vectors.steps
    assert report["mismatches"] == report["code_mismatches"] == 0
    assert report["max_abs_error"] < 1e-9


def test_bad_trim_settings_are_refused() -> None:
    """Negative or non-integer trims and a non-positive trim decay: ParameterError."""
    from visalign_opt import paper_stage

    for bad in (-1, 1.5, "1", None, 11):
        with pytest.raises(ParameterError):
            RedundantQPController(paper_stage(), trims=bad)
    with pytest.raises(ParameterError):
        ReliefOptions(trim_decay=0.0)
