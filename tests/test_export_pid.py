"""The joint PIDs on the C step: the Python baselines' vectors replay exactly, the loop is theirs.

The paper's recipe (``pid3``: U, V, W powered, X dragged) and the four joint PIDs (``pid4``)
are recorded in the closed loop on the Python controllers and replayed through the exported
step (same phase and fault codes, forces within 1e-9 N + 1e-9 relative); then the same worlds
run on :class:`~visalign_opt.export.CompiledController` (recipes ``pid3-c``, ``pid4-c``) and
end where the Python runs end.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from move_and_hold import move_and_hold
from test_export_c_step import (
    DRAWING,
    PHASES,
    _fault_session,
    _record_alignment,
    _replay,
    _sanitized_replay,
)

from visalign_opt import Pose2D, paper_stage
from visalign_opt.control import FourAxisPID, ThreeAxisPID
from visalign_opt.control.reference import HoldReference
from visalign_opt.exceptions import ParameterError
from visalign_opt.export import (
    CompiledController,
    TestVectors,
    VectorRecorder,
    build,
    export_controller,
)
from visalign_opt.export.build import PARAMS_SOURCE
from visalign_opt.export.compiled import init, load_library
from visalign_opt.export.config import controller_params
from visalign_opt.export.params import params_struct
from visalign_opt.export.writer import render
from visalign_opt.params import PlantParams
from visalign_opt.scenarios import Scenario, build_setup, random_scenarios, run_scenario

RECIPES = ("pid3", "pid4")


@pytest.fixture(scope="module", params=RECIPES)
def exported(request: pytest.FixtureRequest,
             tmp_path_factory: pytest.TempPathFactory) -> tuple[str, object, TestVectors, Path]:
    """The paper world's alignment on a joint-PID recipe, recorded, exported and built."""
    recipe = request.param
    controller, vectors, reason = _record_alignment(DRAWING[0], recipe)
    assert reason == "aligned"
    folder = export_controller(controller, tmp_path_factory.mktemp(recipe), vectors=vectors)
    build(folder)
    return recipe, controller, vectors, folder


def _exact(report: dict, vectors: TestVectors) -> None:
    assert report["status"] == 0, report["stderr"]
    assert report["steps"] == vectors.steps
    assert report["mismatches"] == report["code_mismatches"] == report["resets_failed"] == 0
    assert report["max_abs_error"] < 1e-9


def test_paper_world_alignment_replays_exactly(exported: tuple) -> None:
    """Every step of the paper world's alignment: the same phases, forces within 1e-9 N."""
    recipe, _, vectors, folder = exported
    assert set(vectors.codes) == PHASES and vectors.steps > 4000
    numbers = (folder / PARAMS_SOURCE).read_text()
    assert "    .kind = 1, " in numbers
    assert f"    .joint_axes = {3 if recipe == 'pid3' else 4}, " in numbers
    _exact(_replay(folder, vectors), vectors)


def test_random_worlds_replay_exactly(exported: tuple) -> None:
    """Two random worlds, one controller each, on the same export: the same numbers."""
    recipe, controller, _, folder = exported
    vectors = TestVectors()
    for scenario in [replace(s, commissioned=False) for s in random_scenarios(2, seed=5)]:
        ctrl, recorded, _ = _record_alignment(scenario, recipe)
        assert render(ctrl) == render(controller)  # the same set-up: one export serves all
        vectors.extend(recorded)
    _exact(_replay(folder, vectors), vectors)


def test_fault_codes_and_safe_stop_replay_exactly(exported: tuple) -> None:
    """NaN, slipped, out-of-range encoders and a NaN time: the same fault codes and zeros."""
    recipe, _, _, folder = exported
    vectors = _fault_session(recipe)
    assert {16, 17, 18, 19} <= set(vectors.codes)  # each fault was recorded
    _exact(_replay(folder, vectors), vectors)


def _clip_session(recipe: str) -> tuple[TestVectors, float]:
    """A hold 1 mm away from where the stage is: the drives' force limit clips the command.

    Returns the vectors and the largest recorded |force| [N].
    """
    setup = build_setup(DRAWING[0], recipe)
    rec = VectorRecorder(setup.controller)
    plant = setup.plant
    rec.reset(HoldReference(setup.stage, Pose2D(1e-3, -0.5e-3, 0.0)), plant.state.encoders,
              plant.state.t)
    worst = 0.0
    for _ in range(800):
        u = rec.step(plant.state.t, plant.state.encoders)
        worst = max(worst, float(np.max(np.abs(u))))
        plant.step(u, setup.controller.dt)
    return rec.vectors, worst


def test_saturated_commands_replay_exactly(exported: tuple) -> None:
    """Commands clipped at the force limit (the observers told): the same forces after."""
    recipe, controller, _, folder = exported
    vectors, worst = _clip_session(recipe)
    assert worst == controller.params.force_limit  # the clip was hit
    _exact(_replay(folder, vectors), vectors)


def test_no_undefined_behaviour_or_bad_access(exported: tuple) -> None:
    """The joint-PID branch under AddressSanitizer and UBSan: alignment, faults, the clip."""
    recipe, _, vectors, folder = exported
    combined = TestVectors(list(vectors.lines))
    combined.extend(_fault_session(recipe))
    combined.extend(_clip_session(recipe)[0])
    _sanitized_replay(folder, combined)


def test_another_recording_differs(exported: tuple) -> None:
    """The comparison can fail: the other recipe's alignment on this export's numbers."""
    recipe, _, _, folder = exported
    other = RECIPES[1 - RECIPES.index(recipe)]
    _, vectors, _ = _record_alignment(DRAWING[0], other)
    report = _replay(folder, vectors)
    assert report["status"] == 1 and report["mismatches"] > 0


class _Twin:
    """The Python controller in the loop; the compiled one fed the same input beside it.

    Counts the steps whose forces differ beyond 1e-9 N + 1e-9 relative, whose phase or fault
    differs, and the calls of ``finished`` and ``settle_budget`` that disagree.
    """

    def __init__(self, python: object, compiled: CompiledController) -> None:
        self.python, self.compiled = python, compiled
        self.force, self.phase, self.finish, self.steps = 0, 0, 0, 0

    def __getattr__(self, name: str) -> object:
        return getattr(self.python, name)

    def reset(self, reference: object, encoders: object, t: float = 0.0, **kw: object) -> None:
        self.python.reset(reference, encoders, t, **kw)  # type: ignore[attr-defined]
        self.compiled.reset(reference, encoders, t, **kw)  # type: ignore[arg-type]
        self.finish += self.compiled.settle_budget != self.python.settle_budget  # type: ignore

    def step(self, t: float, encoders: object) -> np.ndarray:
        u = self.python.step(t, encoders)  # type: ignore[attr-defined]
        u_c = self.compiled.step(t, encoders)
        self.force += bool(np.any(np.abs(u_c - u) > 1e-9 + 1e-9 * np.abs(u)))
        self.phase += (self.compiled.phase != self.python.phase  # type: ignore[attr-defined]
                       or (self.compiled.fault is None) != (self.python.fault is None))  # type: ignore
        self.steps += 1
        return u

    def finished(self, t: float) -> bool:
        done = bool(self.python.finished(t))  # type: ignore[attr-defined]
        self.finish += bool(self.compiled.finished(t)) != done
        return done


@pytest.mark.parametrize(("controller", "delay"), [
    (FourAxisPID(paper_stage(), PlantParams(), integral=False, dither=False, delay=0), 0),
    (ThreeAxisPID(paper_stage(), PlantParams(), dither=False), 1),
    (FourAxisPID(paper_stage(), PlantParams()), 1)],
    ids=["pd4-no-dither-no-delay", "pid3-no-dither", "pid4"])
def test_other_designs_step_as_python(controller: object, delay: int) -> None:
    """A PD without delay, PIDs without the dither: forces, phases and ``finished`` agree."""
    twin = _Twin(controller, CompiledController(controller))  # type: ignore[arg-type]
    move_and_hold(twin, delay, 2.5e-4)
    assert twin.steps > 400
    assert twin.force == twin.phase == twin.finish == 0


#: worlds for the closed loop: the paper's recipe's world and random ones
WORLDS = [Scenario(), *random_scenarios(2, seed=7)]


@pytest.mark.parametrize("scenario", WORLDS, ids=[s.name for s in WORLDS])
def test_paper_recipe_on_c_ends_where_python_ends(scenario: Scenario) -> None:
    """pid3 against pid3-c: the same outcome and moves, the true residual within 1 nm."""
    python, _ = run_scenario(scenario, "pid3")
    on_c, _ = run_scenario(scenario, "pid3-c")
    assert on_c.controller == "CompiledController" and on_c.reason == python.reason
    assert on_c.n_moves == python.n_moves
    diff = np.abs(on_c.final_true.as_array() - python.final_true.as_array())
    assert diff[0] < 1e-9 and diff[1] < 1e-9 and diff[2] < 1e-9


def test_four_joint_pids_on_c_end_where_python_ends() -> None:
    """pid4 against pid4-c on a random world: the same outcome, moves and residual."""
    scenario = WORLDS[1]
    python, _ = run_scenario(scenario, "pid4")
    on_c, _ = run_scenario(scenario, "pid4-c")
    assert on_c.reason == python.reason and on_c.n_moves == python.n_moves
    assert np.max(np.abs(on_c.final_true.as_array() - python.final_true.as_array())) < 1e-9


def test_the_numbers_come_from_the_python_controller(monkeypatch: pytest.MonkeyPatch) -> None:
    """The joint dither's module constant and the design's knobs reach the export."""
    from visalign_opt.control.controllers import joint_pid

    base = controller_params(ThreeAxisPID(paper_stage(), PlantParams()))
    monkeypatch.setattr(joint_pid, "JOINT_DITHER_AMPLITUDE", 2.5)
    changed = controller_params(ThreeAxisPID(paper_stage(), PlantParams()))
    assert changed["relief_amplitude_n"] == 2.5 * PlantParams().friction_static
    assert base["relief_amplitude_n"] != changed["relief_amplitude_n"]
    pd = controller_params(FourAxisPID(paper_stage(), PlantParams(), integral=False))
    assert pd["joint_axes"] == 4 and not pd["integral"] and pd["dither_period"] == 4
    assert base["joint_axes"] == 3 and base["dither_period"] == 1
    assert np.all(base["joint_coef"][3] == 0.0) and base["joint_mass"][3] == 0.0
    assert base["alloc_rho"] == 0.0 and base["servo_coef"].sum() == 0.0  # the QP's: unread


def test_the_step_refuses_a_joint_pid_without_joints() -> None:
    """va_init's own range check: the joint-PID kind with no joints is refused by name."""
    python = ThreeAxisPID(paper_stage(), PlantParams())
    on_c = CompiledController(python)
    raw = params_struct(controller_params(python))
    raw.joint_axes = 0
    with pytest.raises(ParameterError, match="refused the set-up's numbers"):
        init(load_library(on_c.library), on_c._ctx, raw)
