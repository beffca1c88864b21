"""CompiledController: the loop on the C step gives the Python controller's outcome."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from visalign_opt import Pose2D, paper_stage
from visalign_opt.control import RedundantQPController
from visalign_opt.control.reference import HoldReference
from visalign_opt.exceptions import CompilerNotFound, ControlError, StrokeError
from visalign_opt.export import CompiledController
from visalign_opt.export.compiled import compiled_library
from visalign_opt.loop.protocols import Controller
from visalign_opt.params import PlantParams
from visalign_opt.scenarios import STANDARD_SCENARIOS, align_setup, build_setup, random_scenarios


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A compiled-step cache of this module's own."""
    return tmp_path_factory.mktemp("cstep-cache")


CASES = [(STANDARD_SCENARIOS[0], "qp4"), *((s, "qp4") for s in random_scenarios(2, seed=11)),
         (STANDARD_SCENARIOS[0], "qp3")]


@pytest.mark.parametrize(("scenario", "recipe"), CASES,
                         ids=[f"{s.name}-{r}" for s, r in CASES])
def test_alignment_on_c_matches_python(scenario, recipe: str, cache: Path) -> None:
    """Same outcome, same number of moves, true residual within 1 nm (and 1 nrad)."""
    python = align_setup(build_setup(scenario, recipe))
    setup = build_setup(scenario, recipe)
    compiled = CompiledController(setup.controller, cache=cache)
    assert isinstance(compiled, Controller)
    on_c = align_setup(replace(setup, controller=compiled))
    assert on_c.reason == python.reason == "aligned"
    assert on_c.n_moves == python.n_moves
    assert on_c.controller == "CompiledController"
    diff = np.abs(on_c.final_true.as_array() - python.final_true.as_array())
    assert diff[0] < 1e-9 and diff[1] < 1e-9 and diff[2] < 1e-9
    assert len(on_c.hold.t) == len(python.hold.t)  # the hold ran as long


def test_one_library_serves_every_setup(cache: Path) -> None:
    """Commissioned models, the drawing's, a failed drive, no delay: one build, loaded once."""
    library = compiled_library(None, cache)
    stamp = library.stat().st_mtime_ns
    setups = [build_setup(STANDARD_SCENARIOS[1], "qp4").controller,
              build_setup(replace(STANDARD_SCENARIOS[0], commissioned=False), "qp4").controller,
              build_setup(STANDARD_SCENARIOS[0], "qp3").controller,
              RedundantQPController(paper_stage(), PlantParams(), 5e-4, delay=0)]
    for controller in setups:
        assert CompiledController(controller, cache=cache).library == library
    assert library.stat().st_mtime_ns == stamp
    assert [p for p in cache.iterdir() if not p.name.startswith(".")] == [library.parent]


def test_missing_compiler_is_named_at_first_build(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Without a compiler and without a built step: CompilerNotFound, not a crash."""
    controller = build_setup(STANDARD_SCENARIOS[0], "qp4").controller
    monkeypatch.setenv("CC", "")
    monkeypatch.setenv("PATH", "")
    with pytest.raises(CompilerNotFound, match="no C compiler"):
        CompiledController(controller, cache=tmp_path)


def test_fault_gives_the_safe_stop_and_a_message(cache: Path) -> None:
    """A NaN encoder: zero force from then on, ``fault`` says why; reset clears it."""
    setup = build_setup(STANDARD_SCENARIOS[0], "qp4")
    compiled = CompiledController(setup.controller, cache=cache)
    enc = setup.plant.state.encoders
    compiled.reset(HoldReference(setup.stage, Pose2D(5e-6, 0.0, 0.0)), enc, 0.0)
    assert np.any(compiled.step(0.0, enc) != 0.0) and compiled.fault is None
    u = compiled.step(2.5e-4, np.array([math.nan, 0.0, 0.0, 0.0]))
    assert np.all(u == 0.0) and "non-finite encoder" in compiled.fault
    assert np.all(compiled.step(5e-4, enc) == 0.0)  # the safe stop holds
    compiled.reset(HoldReference(setup.stage), enc, 7.5e-4)
    assert compiled.fault is None
    compiled.raise_on_fault = True
    with pytest.raises(ControlError, match="closure residual"):
        compiled.step(1e-3, enc + np.array([1e-3, 0.0, 0.0, 0.0]))


def test_reference_beyond_the_usable_stroke_is_refused(cache: Path) -> None:
    """As the Python controller: StrokeError at reset, nothing moves."""
    setup = build_setup(STANDARD_SCENARIOS[0], "qp4")
    compiled = CompiledController(setup.controller, cache=cache)
    far = Pose2D(compiled.usable_stroke + 5e-6, 0.0, 0.0)
    with pytest.raises(StrokeError):
        compiled.reset(HoldReference(setup.stage, far), np.zeros(4), 0.0)


def test_settle_budget_follows_the_failed_drive_dither(cache: Path) -> None:
    """With X failed, a hold with relief turns the dither off: the budget drops like Python's."""
    python = build_setup(STANDARD_SCENARIOS[0], "qp3").controller
    compiled = CompiledController(build_setup(STANDARD_SCENARIOS[0], "qp3").controller,
                                  cache=cache)
    assert compiled.settle_budget == python.settle_budget
    hold, enc = HoldReference(python.stage), np.zeros(4)
    for relief in (True, False):
        python.reset(hold, enc, 0.0, relief=relief)
        compiled.reset(hold, enc, 0.0, relief=relief)
        assert compiled.settle_budget == python.settle_budget
    python.reset(hold, enc, 0.0, relief=True)
    assert python.settle_budget < compiled.settle_budget  # the two differ: not a constant
