"""examples/cyclic_task.c: encoder samples from a CSV in, the Python controller's forces out."""

from __future__ import annotations

import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np

from visalign_opt import Pose2D
from visalign_opt.control.reference import HoldReference
from visalign_opt.export import VectorRecorder, compiler, export_controller
from visalign_opt.export.build import CFLAGS, PARAMS_SOURCE
from visalign_opt.scenarios import STANDARD_SCENARIOS, TUNING, build_setup

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "cyclic_task.c"


def test_cyclic_task_reproduces_the_python_hold(tmp_path: Path) -> None:
    """A closed-loop hold with relief recorded in Python, fed to the example as a CSV."""
    setup = build_setup(replace(STANDARD_SCENARIOS[0], commissioned=False), "qp4")
    rec = VectorRecorder(setup.controller)
    plant = setup.plant
    pose = Pose2D(3e-6, -2e-6, 4e-6)
    rec.reset(HoldReference(setup.stage, pose), plant.state.encoders, plant.state.t,
              relief=True)
    samples, forces = [], []
    for _ in range(2000):  # 0.5 s: the move's settle and the start of the relief proper
        state = plant.state
        samples.append((state.t, *state.encoders))
        forces.append(rec.step(state.t, state.encoders))
        plant.step(forces[-1], TUNING.dt)
    codes = rec.vectors.codes  # one per step: the recorder saw only this hold
    assert {2, 3} <= set(codes)
    folder = export_controller(setup.controller, tmp_path / "qp4")
    binary = tmp_path / "cyclic_task"
    subprocess.run([*compiler(), *CFLAGS, "-I", str(folder), "-o", str(binary), str(EXAMPLE),
                    str(folder / "visalign_step.c"), str(folder / PARAMS_SOURCE), "-lm"],
                   check=True, capture_output=True)
    encoders = tmp_path / "encoders.csv"
    encoders.write_text("t,U,V,W,X\n" + "".join(",".join(repr(float(v)) for v in row) + "\n"
                                                for row in samples))
    out = tmp_path / "forces.csv"
    subprocess.run([str(binary), str(encoders), str(out), repr(pose.x), repr(pose.y),
                    repr(pose.phi)], check=True)
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (len(samples), 6)
    assert list(table[:, 1].astype(int)) == codes
    np.testing.assert_allclose(table[:, 2:], np.array(forces), rtol=1e-9, atol=1e-9)
