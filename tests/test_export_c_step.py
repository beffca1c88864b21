"""The exported C step replays the Python controller's closed-loop vectors exactly."""

from __future__ import annotations

import json
import math
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from joint_pid import JointPID
from move_and_hold import move_and_hold

from visalign_opt import Pose2D, paper_stage
from visalign_opt.control import RedundantQPController, ThreeAxisPID
from visalign_opt.control.controllers import redundant_qp
from visalign_opt.control.reference import HoldReference
from visalign_opt.exceptions import CompilerNotFound, InputError, ParameterError
from visalign_opt.export import TestVectors, VectorRecorder, build, compiler, export_controller
from visalign_opt.export.build import CFLAGS, HARNESS, PARAMS_SOURCE
from visalign_opt.export.writer import render, step_sources
from visalign_opt.params import PlantParams
from visalign_opt.scenarios import (
    STANDARD_SCENARIOS,
    TUNING,
    Scenario,
    align_setup,
    build_setup,
    random_scenarios,
)

PHASES = {1, 2, 3, 4}  # move, settle, relief, done
#: the standard worlds with the drawing's stage model (one set-up: one export serves all)
DRAWING = [replace(s, commissioned=False) for s in STANDARD_SCENARIOS]


def _record_alignment(scenario: Scenario, recipe: str = "qp4"
                      ) -> tuple[object, TestVectors, str]:
    """The Python controller's resets and steps over one alignment of ``scenario``."""
    setup = build_setup(scenario, recipe)
    rec = VectorRecorder(setup.controller)
    result = align_setup(replace(setup, controller=rec))
    rec.vectors.comments.append(f"{scenario.name}: {result.reason}")
    return setup.controller, rec.vectors, str(result.reason)


def _replay(folder: Path, vectors: TestVectors) -> dict:
    """Run the harness on ``vectors``; its JSON report (plus the exit status)."""
    vectors.write(folder / "vectors.txt")
    proc = subprocess.run([f"./{HARNESS}", "vectors.txt"], cwd=folder, capture_output=True,
                          text=True, check=False)
    report = json.loads(proc.stdout)
    report["status"] = proc.returncode
    report["stderr"] = proc.stderr
    return report


def _sanitized_replay(folder: Path, vectors: TestVectors) -> None:
    """Build the harness with AddressSanitizer and UBSan; ``vectors`` replay clean and equal."""
    vectors.write(folder / "sanitized.txt")
    subprocess.run([*compiler(), *CFLAGS, "-g", "-fsanitize=address,undefined",
                    "-fno-sanitize-recover=all", "-o", "va_sanitized", "va_replay.c",
                    "visalign_step.c", PARAMS_SOURCE, "-lm"], cwd=folder, check=True,
                   capture_output=True)
    proc = subprocess.run(["./va_sanitized", "sanitized.txt"], cwd=folder, capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads(proc.stdout)["mismatches"] == 0


def _codes(vectors: TestVectors) -> set[int]:
    return set(vectors.codes)


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, TestVectors, Path]:
    """The paper world's alignment (the drawing's stage model), recorded, exported, built."""
    controller, vectors, reason = _record_alignment(DRAWING[0])
    assert reason == "aligned"
    folder = export_controller(controller, tmp_path_factory.mktemp("qp4"), vectors=vectors)
    build(folder)
    return controller, vectors, folder


def test_paper_world_alignment_replays_exactly(paper: tuple) -> None:
    """Every step of the paper world's alignment: same phase, forces within 1e-9 N."""
    _, vectors, folder = paper
    assert _codes(vectors) == PHASES  # the recording went through every phase
    report = _replay(folder, vectors)
    assert report["status"] == 0, report["stderr"]
    assert report["steps"] == vectors.steps > 4000
    assert report["mismatches"] == report["code_mismatches"] == 0
    assert report["max_abs_error"] < 1e-9


def test_random_worlds_and_process_force_replay_exactly(paper: tuple) -> None:
    """Three random worlds and a process force, one controller each: the same numbers."""
    controller, _, folder = paper
    vectors = TestVectors()
    worlds = [replace(s, commissioned=False) for s in random_scenarios(3, seed=5)]
    worlds.append(Scenario("process force", process_force=(2.0, -1.0, 0.0), commissioned=False))
    for scenario in worlds:
        ctrl, recorded, _ = _record_alignment(scenario)
        assert render(ctrl) == render(controller)  # the same set-up: one export serves all
        vectors.extend(recorded)
    report = _replay(folder, vectors)
    assert report["status"] == 0, report["stderr"]
    assert report["steps"] == vectors.steps
    assert report["mismatches"] == 0 and report["max_abs_error"] < 1e-9


def test_commissioned_setup_replays_exactly(tmp_path: Path) -> None:
    """A commissioned stage model (another h) exports its own numbers and replays exactly."""
    scenario = STANDARD_SCENARIOS[1]  # a geometry error; commissioned
    assert scenario.commissioned
    controller, vectors, _ = _record_alignment(scenario)
    h = controller.stage.paper_h  # type: ignore[attr-defined]
    assert h != 0.15
    folder = export_controller(controller, tmp_path, vectors=vectors)
    assert f"    .paper_h = {h!r}, " in (folder / PARAMS_SOURCE).read_text()
    build(folder)
    report = _replay(folder, vectors)
    assert report["status"] == 0, report["stderr"]
    assert report["mismatches"] == 0 and report["steps"] == vectors.steps


def _fault_session(recipe: str = "qp4") -> TestVectors:
    """A move with faults injected, each followed by the safe stop and a reset that clears it.

    The faults: a NaN encoder, a slipped encoder (1 mm on U), one beyond the stops, a NaN time.
    """
    setup = build_setup(DRAWING[0], recipe)
    rec = VectorRecorder(setup.controller)
    plant, stage = setup.plant, setup.stage
    goal = Pose2D(20e-6, -10e-6, 5e-5)
    rec.reset(setup.plan(stage, Pose2D(), goal), plant.state.encoders, plant.state.t)
    faults = ([math.nan, 0.0, 0.0, 0.0], [1e-3, 0.0, 0.0, 0.0], [5e-3, 0.0, 0.0, 0.0], None)
    for k in range(600):
        state = plant.state
        enc, t = state.encoders.copy(), state.t
        slot = k // 150
        if k % 150 == 60:  # a fault
            bad = faults[slot]
            if bad is None:
                t = math.nan
            else:
                enc = enc + np.array(bad) if not math.isnan(bad[0]) else np.array(bad)
        if k % 150 == 80:  # the safe stop lasts until a reset: a hold where the stage is
            rec.reset(HoldReference(stage, stage.forward(enc)), enc, t)
        u = rec.step(t, enc)
        plant.step(u, TUNING.dt)
    return rec.vectors


def test_fault_codes_and_safe_stop_replay_exactly(paper: tuple) -> None:
    """NaN, slipped, out-of-range encoders and a NaN time: the same fault codes and zeros."""
    _, _, folder = paper
    vectors = _fault_session()
    assert {16, 17, 18, 19} <= _codes(vectors)  # each fault was recorded
    report = _replay(folder, vectors)
    assert report["status"] == 0, report["stderr"]
    assert report["code_mismatches"] == 0 and report["mismatches"] == 0


def _stop_session() -> tuple[TestVectors, set[str], bool]:
    """Readings racing into the stops (open loop); the safe commands applied, and the fault.

    The encoders say the platform runs at 40 mm/s in x from 2.9 mm, past the usable stroke
    and back: the stroke rows become unreachable or contradictory, the allocator applies its
    braking command (found=False, which also freezes the integrator), and finally the
    readings go beyond the stops (a fault).
    """
    setup = build_setup(DRAWING[0], "qp4")
    rec = VectorRecorder(setup.controller)
    x0, dt = 2.9e-3, TUNING.dt
    rec.reset(HoldReference(setup.stage, Pose2D(x0, 0.0, 0.0)), np.array([x0, 0.0, -x0, 0.0]))
    safe = set()
    for k in range(400):
        x = x0 + 40e-3 * dt * (k if k < 100 else 200 - k)
        rec.step(k * dt, np.array([x, 0.0, -x, 0.0]))
        allocation = setup.controller.last_allocation
        if not allocation.found:
            safe.add(allocation.safe_command)
    return rec.vectors, safe, setup.controller.fault is not None


def test_safe_command_at_the_stops_replays_exactly(paper: tuple) -> None:
    """The braking safe command near the stops (see _stop_session): the same forces."""
    _, _, folder = paper
    vectors, safe, faulted = _stop_session()
    assert "braking" in safe and faulted
    report = _replay(folder, vectors)
    assert report["status"] == 0, report["stderr"]
    assert report["mismatches"] == 0 and report["max_abs_error"] < 1e-9


def test_no_undefined_behaviour_or_bad_access(paper: tuple) -> None:
    """The step under AddressSanitizer and UBSan over the alignment, faults and the stops."""
    _, vectors, folder = paper
    combined = TestVectors(list(vectors.lines))
    combined.extend(_fault_session())
    combined.extend(_stop_session()[0])
    _sanitized_replay(folder, combined)


@pytest.mark.parametrize(("delay", "dt"), [(0, 2.5e-4), (1, 5e-4)])
def test_other_delay_and_period_replay_exactly(delay: int, dt: float, tmp_path: Path) -> None:
    """No computation delay, or a 0.5 ms period: a move and a hold with relief, the same."""
    stage = paper_stage()
    controller = RedundantQPController(stage, PlantParams(), dt, delay=delay)
    rec = VectorRecorder(controller)
    move_and_hold(rec, delay, dt)
    assert _codes(rec.vectors) == PHASES
    folder = export_controller(controller, tmp_path, vectors=rec.vectors)
    assert f"    .delay = {delay}, " in (folder / PARAMS_SOURCE).read_text()
    build(folder)
    report = _replay(folder, rec.vectors)
    assert report["status"] == 0, report["stderr"]
    assert report["mismatches"] == 0 and report["max_abs_error"] < 1e-9


def test_harness_finds_a_changed_force(paper: tuple) -> None:
    """The comparison can fail: one recorded force moved by 1 µN is reported."""
    _, vectors, folder = paper
    lines = list(vectors.lines)
    k = next(i for i, line in enumerate(lines) if line.startswith("S") and i > 500)
    parts = lines[k].split()
    parts[7] = repr(float(parts[7]) + 1e-6)
    lines[k] = " ".join(parts)
    report = _replay(folder, TestVectors(lines))
    assert report["status"] == 1 and report["mismatches"] == 1
    _replay(folder, vectors)  # put the file back


def test_numbers_come_from_the_python_modules(paper: tuple,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """A module constant of the controller changes the export (nothing is retyped in C)."""
    controller, _, folder = paper
    numbers = (folder / PARAMS_SOURCE).read_text()
    assert f"    .integral_learn_error = {redundant_qp.INTEGRAL_LEARN_ERROR!r}, " in numbers
    monkeypatch.setattr(redundant_qp, "INTEGRAL_LEARN_ERROR", 2.5e-6)
    monkeypatch.setattr(redundant_qp, "STEADY_FORCE_MIN", 1.75)
    changed = render(controller)
    assert "    .integral_learn_error = 2.5e-06, " in changed[PARAMS_SOURCE]
    assert "    .steady_force_min = 1.75, " in changed[PARAMS_SOURCE]
    for name, text in step_sources().items():  # the step itself carries no set-up number
        assert changed[name] == text
        for value in ("2.5e-06", "1e-06", "0.0005", "3e-07", "330", "0.075", "0.15"):
            assert value not in text, (name, value)


def test_generated_code_compiles_without_warnings(paper: tuple) -> None:
    """The step, on its own, under the strict flags: no message from the compiler."""
    _, _, folder = paper
    for source in ("visalign_step.c", PARAMS_SOURCE):
        proc = subprocess.run([*compiler(), *CFLAGS, "-pedantic", "-c", source, "-o",
                               "strict.o"], cwd=folder, capture_output=True, text=True,
                              check=False)
        assert proc.returncode == 0 and proc.stderr == "", source


def test_step_uses_no_heap_or_system_calls(paper: tuple) -> None:
    """The step's object file calls only math functions (no malloc, printf, clock).

    memset/memmove are what the compiler itself emits for array initialisation and copies
    (every C compiler, even a freestanding one, requires them); sincos is GCC's fusion of a
    sin and a cos of the same angle.
    """
    _, _, folder = paper
    subprocess.run([*compiler(), *CFLAGS, "-c", "visalign_step.c", "-o", "step.o"], cwd=folder,
                   check=True)
    proc = subprocess.run(["nm", "-u", "step.o"], cwd=folder, capture_output=True, text=True,
                          check=True)
    undefined = {line.split()[-1] for line in proc.stdout.splitlines() if line.strip()}
    assert undefined <= {"asin", "ceil", "cos", "exp", "fmod", "pow", "sin", "sincos", "sqrt",
                         "memset", "memmove", "memcpy", "_GLOBAL_OFFSET_TABLE_"}


def test_missing_compiler_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without any compiler on the path, a CompilerNotFound error names what was tried."""
    monkeypatch.setenv("CC", "no-such-cc")
    monkeypatch.setenv("PATH", "")
    with pytest.raises(CompilerNotFound, match="no C compiler"):
        compiler()


def test_failed_drive_alignments_replay_exactly(tmp_path: Path) -> None:
    """X failed (qp3: the rotation dither, the pose averaged over its period): the same."""
    controller, vectors, reason = _record_alignment(DRAWING[0], "qp3")
    assert reason == "aligned" and _codes(vectors) == PHASES
    for scenario in [replace(s, commissioned=False) for s in random_scenarios(2, seed=3)]:
        ctrl, recorded, _ = _record_alignment(scenario, "qp3")
        assert render(ctrl) == render(controller)
        vectors.extend(recorded)
    folder = export_controller(controller, tmp_path, vectors=vectors)
    numbers = (folder / PARAMS_SOURCE).read_text()
    assert "    .failed = 1, " in numbers and "    .pose_mean = 1, " in numbers
    build(folder)
    report = _replay(folder, vectors)
    assert report["status"] == 0, report["stderr"]
    assert report["mismatches"] == 0 and report["steps"] == vectors.steps
    assert report["max_abs_error"] < 1e-9


def test_controllers_the_step_does_not_cover_are_refused(tmp_path: Path) -> None:
    """Another controller, another stage geometry (ParameterError), a file (InputError)."""
    with pytest.raises(ParameterError, match="RedundantQPController, ThreeAxisPID or "):
        export_controller(JointPID(), tmp_path)
    bent = paper_stage().perturbed(h_scale=1.001)  # a general stage: no closed-form FK
    with pytest.raises(ParameterError, match="another geometry"):
        export_controller(ThreeAxisPID(bent, PlantParams()), tmp_path)
    qp4 = build_setup(DRAWING[0], "qp4").controller
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="expected a folder"):
        export_controller(qp4, tmp_path / "file")
