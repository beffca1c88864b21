"""The C step's runtime parameter block: one build, every set-up's own numbers, bad ones refused."""

from __future__ import annotations

import ctypes
import math
import subprocess
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from move_and_hold import move_and_hold

from visalign_opt import paper_stage
from visalign_opt.control import RedundantQPController
from visalign_opt.control.controllers.relief import Phase
from visalign_opt.control.reference import HoldReference
from visalign_opt.exceptions import ParameterError
from visalign_opt.export import CompiledController, compiler, export_controller
from visalign_opt.export.build import CFLAGS, PARAMS_SOURCE
from visalign_opt.export.compiled import init, load_library
from visalign_opt.export.config import controller_params
from visalign_opt.export.params import (
    FIELDS,
    MAX_DITHER_PERIOD,
    Params,
    check_params,
    params_struct,
)
from visalign_opt.params import PlantParams
from visalign_opt.scenarios import STANDARD_SCENARIOS, align_setup, build_setup

#: a commissioned model (an h error measured on the machine) and the drawing's
MODELS = [(STANDARD_SCENARIOS[1], "qp4"),
          (replace(STANDARD_SCENARIOS[0], commissioned=False), "qp4"),
          (STANDARD_SCENARIOS[0], "qp3")]


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A compiled-step cache of this module's own."""
    return tmp_path_factory.mktemp("cstep-cache")


@pytest.fixture(scope="module")
def values() -> dict[str, Any]:
    """The numbers of the paper world's qp3 set-up (every kind of field is non-trivial)."""
    return controller_params(build_setup(STANDARD_SCENARIOS[0], "qp3").controller)


class Shadow:
    """The Python controller in the loop, with a compiled one fed the same input beside it.

    Records the largest force difference beyond 1e-9 relative [N] and every step whose phase
    or fault differs; the loop runs on the Python controller's forces.
    """

    def __init__(self, python: Any, compiled: CompiledController) -> None:
        self.python, self.compiled = python, compiled
        self.worst, self.phase_mismatches, self.steps = 0.0, 0, 0
        self.phases: set[Phase] = set()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.python, name)

    def reset(self, reference: Any, encoders: Any, t: float = 0.0, **kw: Any) -> None:
        self.python.reset(reference, encoders, t, **kw)
        self.compiled.reset(reference, encoders, t, **kw)

    def step(self, t: float, encoders: Any) -> np.ndarray:
        u = self.python.step(t, encoders)
        u_c = self.compiled.step(t, encoders)
        excess = np.abs(u_c - u) - 1e-9 * np.abs(u)
        self.worst = max(self.worst, float(np.max(excess)))
        self.phase_mismatches += (self.compiled.phase != self.python.phase
                                  or (self.compiled.fault is None) != (self.python.fault is None))
        self.steps += 1
        self.phases.add(self.python.phase)
        return u

    def finished(self, t: float) -> bool:
        return bool(self.python.finished(t))


def test_models_share_one_library_and_each_runs_its_own_numbers(cache: Path) -> None:
    """Three set-ups on one build, all initialised first: each step equals its own Python's."""
    setups = [build_setup(s, r) for s, r in MODELS]
    compiled = [CompiledController(s.controller, cache=cache) for s in setups]
    assert len({c.library for c in compiled}) == 1
    heights = [s.controller.stage.paper_h for s in setups]
    assert heights[0] != heights[1]  # the commissioned model is another machine
    for setup, on_c in zip(setups, compiled, strict=True):
        shadow = Shadow(setup.controller, on_c)
        result = align_setup(replace(setup, controller=shadow))
        assert result.reason == "aligned" and shadow.steps > 4000
        assert shadow.worst <= 1e-9 and shadow.phase_mismatches == 0


@pytest.mark.parametrize(("delay", "dt"), [(0, 2.5e-4), (1, 5e-4)])
def test_other_delay_and_period_run_on_the_same_build(delay: int, dt: float,
                                                      cache: Path) -> None:
    """No delay, or a 0.5 ms period: the one build, stepping as the Python controller."""
    stage = paper_stage()
    python = RedundantQPController(stage, PlantParams(), dt, delay=delay)
    on_c = CompiledController(python, cache=cache)
    assert on_c.library == CompiledController(build_setup(*MODELS[0]).controller,
                                              cache=cache).library
    shadow = Shadow(python, on_c)
    move_and_hold(shadow, delay, dt)
    assert shadow.phases == {Phase.MOVE, Phase.SETTLE, Phase.RELIEF, Phase.DONE}
    assert shadow.worst <= 1e-9 and shadow.phase_mismatches == 0


def test_one_model_on_another_models_numbers_differs(cache: Path) -> None:
    """The comparison can fail: the commissioned loop against the drawing's numbers."""
    commissioned = build_setup(*MODELS[0])
    drawing = build_setup(*MODELS[1]).controller
    shadow = Shadow(commissioned.controller, CompiledController(drawing, cache=cache))
    align_setup(replace(commissioned, controller=shadow))
    assert shadow.worst > 1e-6


def _offsets_program() -> str:
    """C that prints sizeof(va_params), then each member's offset and its default values."""
    lines = ["#include <stdio.h>", "#include <stddef.h>", '#include "visalign_step.h"',
             "int main(void)", "{", "    const va_params *p = &va_default_params;",
             '    printf("%lu\\n", (unsigned long)sizeof(va_params));']
    for f in FIELDS:
        lines.append(f'    printf("{f.name} %lu", (unsigned long)offsetof(va_params, {f.name}));')
        n = math.prod(f.shape)
        cast = "(const double *)" if f.kind == "double" else "(const int *)"
        fmt = "%.17g" if f.kind == "double" else "%d"
        ref = f"p->{f.name}" if not f.shape else f"({cast}p->{f.name})"
        for i in range(n):
            item = ref if not f.shape else f"{ref}[{i}]"
            lines.append(f'    printf(" {fmt}", {item});')
        lines.append('    printf("\\n");')
    lines += ["    return 0;", "}", ""]
    return "\n".join(lines)


def test_the_struct_is_the_compilers_and_the_export_holds_the_python_numbers(
        tmp_path: Path) -> None:
    """The ctypes layout is the compiler's, member by member; the export's numbers read back."""
    controller = build_setup(*MODELS[0]).controller
    folder = export_controller(controller, tmp_path / "qp4")
    (folder / "offsets.c").write_text(_offsets_program())
    subprocess.run([*compiler(), *CFLAGS, "-o", "offsets", "offsets.c", PARAMS_SOURCE],
                   cwd=folder, check=True, capture_output=True)
    out = subprocess.run(["./offsets"], cwd=folder, check=True, capture_output=True,
                         text=True).stdout.splitlines()
    assert int(out[0]) == ctypes.sizeof(Params)
    values = controller_params(controller)
    for f, line in zip(FIELDS, out[1:], strict=True):
        name, offset, *numbers = line.split()
        assert name == f.name and int(offset) == getattr(Params, f.name).offset, f.name
        expected = np.ravel(np.asarray(values[f.name], dtype=float))
        assert np.array_equal(np.array(numbers, dtype=float), expected), f.name


@pytest.mark.parametrize(("field", "bad", "match"), [
    ("ik_coef", np.zeros((4, 4)), "ik_coef"),          # wrong shape
    ("dt", "0.00025", "dt"),                            # a string
    ("dither_period", 12.0, "integer"),                 # a float for an int
    ("failed", 1, "failed"),                            # an int for a flag
    ("preload", True, "preload"),                       # a bool for a number
    ("dither_period", 0, "dither_period"),              # out of range
    ("dither_period", MAX_DITHER_PERIOD + 1, "dither_period"),
    ("delay", 2, "delay"),
    ("settle_tolerance", math.nan, "settle_tolerance"),
    ("force_lo", [0.0, 0.0, math.inf, 0.0], "force_lo"),
])
def test_bad_numbers_are_refused_by_name(values: dict[str, Any], field: str, bad: object,
                                         match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        params_struct({**values, field: bad})


def test_missing_unknown_or_not_a_mapping_is_refused(values: dict[str, Any]) -> None:
    missing = {k: v for k, v in values.items() if k != "bleed"}
    with pytest.raises(ParameterError, match="missing fields \\['bleed'\\]"):
        check_params(missing)
    with pytest.raises(ParameterError, match="unknown fields \\['gain'\\]"):
        check_params({**values, "gain": 1.0})
    with pytest.raises(ParameterError, match="mapping"):
        check_params([1.0, 2.0])  # type: ignore[arg-type]
    assert check_params({**values, "alloc_vlim": math.inf})["alloc_vlim"] == math.inf


def test_the_step_itself_refuses_numbers_it_was_not_built_for(values: dict[str, Any],
                                                              cache: Path) -> None:
    """Past the Python checks: va_init's own range check, as a ParameterError."""
    on_c = CompiledController(build_setup(STANDARD_SCENARIOS[0], "qp3").controller,
                              cache=cache)
    on_c.reset(HoldReference(on_c.stage), np.zeros(4), 0.0)
    on_c.step(0.0, np.zeros(4))
    before = on_c.phase
    lib = load_library(on_c.library)
    raw = params_struct(values)
    raw.dither_period = MAX_DITHER_PERIOD + 1  # a buffer overrun, were it taken
    with pytest.raises(ParameterError, match="refused the set-up's numbers"):
        init(lib, on_c._ctx, raw)
    raw.dither_period, raw.dt = 12, -2.5e-4
    with pytest.raises(ParameterError, match="refused"):
        init(lib, on_c._ctx, raw)
    with pytest.raises(ParameterError, match="Params"):
        init(lib, on_c._ctx, values)  # type: ignore[arg-type]
    assert on_c.phase is before is not Phase.IDLE  # untouched (va_init would make it idle)
