"""The trim after the relief proper, judged on the simulator's true pose and on the C step.

On a Karnopp–Stribeck world of the friction family (carriages ±30 % apart, asymmetric
guides) the relief's sweep drags the platform out of tolerance; the trim settles it again.
The same world without the trim (``trims=0``) is the control, so the test can fail. Under a
50 Hz process ripple the settle cannot hold the platform within a micrometre, and a trim
would leave it wherever the ripple had it: the trim is not taken (the control forces it).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_export_c_step import _replay

from visalign_opt.control import RedundantQPController
from visalign_opt.control.controllers import redundant_qp
from visalign_opt.control.controllers.relief import RecentPeak, ReliefOptions
from visalign_opt.exceptions import ParameterError
from visalign_opt.export import TestVectors, VectorRecorder, build, export_controller
from visalign_opt.metrics import metrics
from visalign_opt.scenarios import align_setup, build_setup, random_scenarios
from visalign_opt.worlds import FAMILIES, family_worlds

#: a commissioned perturbed world of the friction family whose hold the sweep drags off
WORLD = random_scenarios(48, 0, perturbed=True, friction_family=True)[47]
MOVE, SETTLE, RELIEF, DONE = 1, 2, 3, 4


#: a world of the 2 N, 50 Hz ripple in which a trim would end out of tolerance
RIPPLE = next(w for w in family_worlds(FAMILIES["process force"], 5)
              if w.name == "2 N ripple along x, 50 Hz / mc00001")


def _hold(trims: int, world=WORLD) -> tuple[dict, list[int], object, object]:
    """Align ``world`` with ``trims``; (metrics, the phase codes in order, controller, vectors)."""
    setup = build_setup(world, "qp4")
    setup.controller.trims = trims
    recorder = VectorRecorder(setup.controller)
    result = align_setup(replace(setup, controller=recorder))
    codes = recorder.vectors.codes
    changes = [c for i, c in enumerate(codes) if i == 0 or c != codes[i - 1]]
    return metrics(result, setup), changes, setup.controller, recorder.vectors


def _replays_exactly(controller: object, vectors: TestVectors, folder: Path) -> None:
    """Export ``controller``, build it, replay ``vectors``: every step and phase the same."""
    build(export_controller(controller, folder))
    report = _replay(folder, vectors)
    assert report["status"] == 0, report["stderr"]
    assert report["steps"] == vectors.steps
    assert report["mismatches"] == report["code_mismatches"] == 0
    assert report["max_abs_error"] < 1e-9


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
    _replays_exactly(controller, vectors, tmp_path)


@pytest.fixture(scope="module")
def ripple() -> dict[str, tuple]:
    """The ripple world as the controller runs it, and with the trim forced (the control)."""
    out = {"judged": _hold(1, RIPPLE)}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(redundant_qp, "TRIM_SETTLE_SPREAD", np.inf)
        out["forced"] = _hold(1, RIPPLE)
    return out


def test_a_ripple_the_settle_cannot_hold_takes_no_trim(ripple: dict) -> None:
    """The settle swings beyond TRIM_SETTLE_SPREAD: no trim, and the true pose stays in."""
    m, changes, _, _ = ripple["judged"]
    assert changes[-3:] == [SETTLE, RELIEF, DONE] and SETTLE not in changes[-2:]
    assert m["true_within_tolerance"] and m["residual_xy_um"] < 1.0


def test_a_forced_trim_under_the_ripple_ends_out_of_tolerance(ripple: dict) -> None:
    """The control: trimming anyway leaves the platform where the ripple had it."""
    m, changes, _, _ = ripple["forced"]
    assert changes[-5:] == [SETTLE, RELIEF, SETTLE, RELIEF, DONE]
    assert not m["true_within_tolerance"] and m["residual_xy_um"] > 1.0


def test_the_refused_trim_replays_exactly_on_the_c_step(ripple: dict, tmp_path: Path) -> None:
    """The C step judges the settle's spread the same way: same phases, same forces."""
    _, _, controller, vectors = ripple["judged"]
    _replays_exactly(controller, vectors, tmp_path)


@pytest.mark.parametrize("n", [1, 3, 8])
def test_recent_peak_is_the_max_since_the_previous_block_began(n: int) -> None:
    """Against a brute-force max over the samples of the current and the previous block."""
    samples = np.random.default_rng(n).exponential(size=50)
    peak = RecentPeak(n)
    assert peak.value == 0.0
    for k, x in enumerate(samples):
        peak.add(float(x))
        start = max(0, (k // n - 1) * n)  # the previous block's first sample
        assert peak.value == samples[start:k + 1].max()
        assert samples[max(0, k + 1 - n):k + 1].max() <= peak.value  # covers the last n
    peak.reset()
    assert peak.value == 0.0


def test_bad_trim_settings_are_refused() -> None:
    """Negative or non-integer trims and a non-positive trim decay: ParameterError."""
    from visalign_opt import paper_stage

    for bad in (-1, 1.5, "1", None, 11):
        with pytest.raises(ParameterError):
            RedundantQPController(paper_stage(), trims=bad)
    with pytest.raises(ParameterError):
        ReliefOptions(trim_decay=0.0)
