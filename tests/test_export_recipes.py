"""The recipes on the C step: ``visalign align --backend c`` and ``monte_carlo.py qp4-c``.

The reference is the same world run on the Python controller: the same outcome and moves,
the true residual within 1 nm, the internal force after the hold within 1 mN.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import replace

import pytest

from visalign_opt import paper_stage
from visalign_opt.cli import main
from visalign_opt.control.controllers import RedundantQPController
from visalign_opt.exceptions import ParameterError
from visalign_opt.export.compiled import CompiledController
from visalign_opt.export.recipes import compiled_recipe, sweep_task_on, with_backend
from visalign_opt.loop.commissioning import calibrate_stage_size
from visalign_opt.scenarios import (
    CONTROLLERS,
    ControllerRecipe,
    Scenario,
    build_setup,
    commission,
    sweep_task,
)

WORLD = Scenario("c-world", dx=200e-6, dy=-40e-6, dphi=1.5e-3, friction_scale=1.3, seed=5)


def _no_c_step(*args: object) -> None:
    """A recipe's controller factory that is none of the C step's."""


def test_a_recipe_on_c_is_the_recipe_with_its_step_compiled() -> None:
    chosen = compiled_recipe("qp4")
    assert chosen.name == "qp4-c" and compiled_recipe(chosen) is chosen
    assert chosen.axes == 4 and chosen.unpowered == CONTROLLERS["qp4"].unpowered
    assert compiled_recipe("qp3").unpowered == ("X",)
    assert pickle.loads(pickle.dumps(chosen)).name == "qp4-c"  # for the sweep's workers
    assert isinstance(build_setup(WORLD, chosen).controller, CompiledController)
    assert with_backend(["qp4", "pid4"], "python") == ["qp4", "pid4"]
    assert [r.name for r in with_backend(["pid4", "pid3"], "c")] == ["pid4-c", "pid3-c"]
    assert isinstance(build_setup(WORLD, "pid3-c").controller, CompiledController)
    assert compiled_recipe("pid3").paper_quintic and compiled_recipe("pid3").unpowered == ("X",)
    with pytest.raises(ParameterError):
        compiled_recipe("nope")
    foreign = ControllerRecipe("mine", "a controller without a C step", 4, _no_c_step)
    with pytest.raises(ParameterError, match="no C step"):
        compiled_recipe(foreign)
    with pytest.raises(ParameterError, match="backend"):
        with_backend(["qp4"], "fortran")


def test_the_sweep_task_on_c_gives_the_python_row() -> None:
    python = sweep_task((WORLD.to_dict(), "qp4"))
    on_c = sweep_task_on((WORLD.to_dict(), "qp4-c"))
    assert sweep_task_on((WORLD.to_dict(), "qp4"))["controller"] == "qp4"
    assert on_c["controller"] == "qp4-c" and python["success"]
    for key in ("success", "reason", "cycles", "true_within_tolerance"):
        assert on_c[key] == python[key], key
    assert abs(on_c["residual_x_um"] - python["residual_x_um"]) < 1e-3
    assert abs(on_c["residual_y_um"] - python["residual_y_um"]) < 1e-3
    assert abs(on_c["hold_final_internal_N"] - python["hold_final_internal_N"]) < 1e-3


def test_a_machine_on_the_c_step_is_commissioned_with_it(monkeypatch) -> None:
    """A -c recipe's machine is commissioned by the C step: the stage size Python's measures."""
    import visalign_opt.setup.build as build

    built: list[type] = []

    def spy(plant, rig, controller, plan, **options):
        built.append(type(controller))
        return calibrate_stage_size(plant, rig, controller, plan, **options)

    monkeypatch.setattr(build, "calibrate_stage_size", spy)
    # a world of its own (nothing cached): 0.2 % larger than its drawing
    machine = replace(WORLD, name="c-commissioning", h_scale=1.002, seed=11)
    on_c = commission(machine, backend="c")
    assert built == [CompiledController]
    python = commission(machine)
    assert built == [CompiledController, RedundantQPController]
    assert on_c == pytest.approx(python, abs=1e-7)  # the same looks, steps within ~1e-11 N
    assert on_c == pytest.approx(machine.h_scale, abs=1e-4)
    # cached per backend; the -c recipe's model is the C commissioning's
    assert commission(machine, backend="c") == on_c and len(built) == 2
    assert build_setup(machine, "qp4-c").stage.paper_h == \
        pytest.approx(paper_stage().paper_h * on_c, rel=1e-12)
    with pytest.raises(ParameterError, match="backend"):
        commission(machine, backend="fortran")


@pytest.mark.parametrize("controller", ["qp4", "pid3"])
def test_visalign_align_runs_on_the_c_step(controller: str, tmp_path, capsys) -> None:
    args = ["align", "--dx-um", "120", "--dphi-urad", "800", "--seed", "2", "--controller",
            controller]
    assert main([*args, "--json", str(tmp_path / "py.json")]) == 0
    assert main([*args, "--backend", "c", "--json", str(tmp_path / "c.json")]) == 0
    py = json.loads((tmp_path / "py.json").read_text())
    on_c = json.loads((tmp_path / "c.json").read_text())
    assert py["backend"] == "python" and on_c["backend"] == "c"
    for key in ("residual_x_um", "residual_y_um"):
        assert abs(on_c["metrics"][key] - py["metrics"][key]) < 1e-3, key
    assert on_c["metrics"]["cycles"] == py["metrics"]["cycles"]
