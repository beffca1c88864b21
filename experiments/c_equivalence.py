"""Is the compiled C step the Python controller? Replayed vectors and the loop on C, per world.

For the paper world and ``--n`` random worlds (commissioned, as every world is by default),
for the four-drive QP recipe ``qp4``, the three-drive one with X (``qp3``) or U failed
(``qp3-U``) and the joint PIDs (``pid4``, the paper's recipe ``pid3``): the Python
controller's alignment is recorded step by step (:class:`~visalign_opt.export.VectorRecorder`),
its set-up exported and built with the system compiler, and the harness replays every step
through the C step (same phase and fault codes, forces within 1e-9 N + 1e-9 relative); then
the same world is aligned again with :class:`~visalign_opt.export.CompiledController` (the
loop on C), and its outcome, moves and true residual are compared with Python's. As a
yardstick of the closed loop's own sensitivity, the world also runs on the Python controller
with the ``active-set`` QP backend (the algorithm the C step ports) instead of the recipe's
DAQP: the two Python runs' QP
answers differ by ~1e-13 N per step, and where a carriage's stick or slip hinges on that, the
runs end nanometres apart (the QP recipes only: the joint PIDs have no QP; their rows leave
those columns empty).

Prints one row per recipe and writes ``--json`` (default ``results/c_equivalence.json``);
``--recipes`` picks some of them.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from visalign_opt._cli_errors import ArgumentParser, cli_main, output_file, positive_int, seed_int
from visalign_opt.export import CompiledController, VectorRecorder, build, export_controller
from visalign_opt.export.build import HARNESS
from visalign_opt.reporting import is_fast, markdown_table, write_json
from visalign_opt.scenarios import (
    CONTROLLERS,
    TUNING,
    ControllerRecipe,
    Scenario,
    align_setup,
    build_setup,
    random_scenarios,
)
from visalign_opt.worlds import paper_world

DEFAULT_JSON = "results/c_equivalence.json"
#: the recipes compared: four drives, X failed, U failed; the joint PIDs
RECIPES = (CONTROLLERS["qp4"], CONTROLLERS["qp3"],
           ControllerRecipe("qp3-U", "RedundantQPController with U failed", 3,
                            CONTROLLERS["qp3"].controller, unpowered=("U",)),
           CONTROLLERS["pid4"], CONTROLLERS["pid3"])
#: the recipes whose controller is the QP one (the active-set yardstick applies)
QP_RECIPES = ("qp4", "qp3", "qp3-U")


def _replay(controller: object, vectors: object) -> dict:
    """Export ``controller`` with ``vectors``, build, replay; the harness's report."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = export_controller(controller, tmp, vectors=vectors)  # type: ignore[arg-type]
        build(folder)
        proc = subprocess.run([f"./{HARNESS}", "vectors.txt"], cwd=folder, capture_output=True,
                              text=True, check=False)
    return json.loads(proc.stdout)


def _residual_nm(a: object, b: object, arm: float) -> float:
    """The largest difference of two alignments' true residuals, x, y and φ × arm [nm]."""
    d = np.abs(a.final_true.as_array() - b.final_true.as_array())  # type: ignore[attr-defined]
    return float(max(d[0], d[1], d[2] * arm) * 1e9)


def compare(scenario: Scenario, recipe: ControllerRecipe, cache: Path) -> dict:
    """One world and recipe: the replay's report and the loop on C against Python's.

    Also the same world on the Python controller with the ``active-set`` QP backend (the
    algorithm the C step ports; the recipe's default is DAQP): how far two Python runs whose
    QP answers differ by ~1e-13 N end apart, the closed loop's own sensitivity.
    """
    setup = build_setup(scenario, recipe)
    recorder = VectorRecorder(setup.controller)
    python = align_setup(replace(setup, controller=recorder))
    report = _replay(setup.controller, recorder.vectors)
    setup = build_setup(scenario, recipe)
    on_c = align_setup(replace(setup, controller=CompiledController(setup.controller,
                                                                    cache=cache)))
    arm = 0.5 * float(setup.stage.paper_h or 0.0)  # a rotation as a corner's displacement
    row = {"steps": report["steps"], "mismatches": report["mismatches"],
           "code_mismatches": report["code_mismatches"],
           "max_abs_error_N": report["max_abs_error"],
           "same_outcome": bool(on_c.reason == python.reason and on_c.n_moves == python.n_moves),
           "residual_diff_nm": _residual_nm(on_c, python, arm), "python": str(python.reason)}
    if recipe.name in QP_RECIPES:
        setup = build_setup(scenario, recipe)
        twin = recipe.controller(setup.stage, setup.params, TUNING.dt, scenario.qp_preload,
                                 backend="active-set")
        active_set = align_setup(replace(setup, controller=twin))
        row["c_vs_active_set_nm"] = _residual_nm(on_c, active_set, arm)
        row["active_set_vs_daqp_nm"] = _residual_nm(active_set, python, arm)
    return row


def run(n: int, seed: int, recipes: Sequence[str] = tuple(r.name for r in RECIPES)) -> dict:
    """The ``recipes`` on the paper world and ``n`` random worlds (see the module docstring)."""
    worlds = [paper_world(), *random_scenarios(n, seed)]
    rows, cases = [], []
    with tempfile.TemporaryDirectory() as cache:
        for recipe in (r for r in RECIPES if r.name in recipes):
            per = [compare(w, recipe, Path(cache)) for w in worlds]
            cases += [{"recipe": recipe.name, "world": w.name, **c}
                      for w, c in zip(worlds, per, strict=True)]
            rows.append({
                "recipe": recipe.name, "worlds": len(per),
                "steps": sum(c["steps"] for c in per),
                "mismatched_steps": sum(c["mismatches"] for c in per),
                "code_mismatches": sum(c["code_mismatches"] for c in per),
                "max_abs_error_N": max(c["max_abs_error_N"] for c in per),
                "same_outcome": sum(c["same_outcome"] for c in per),
                "max_residual_diff_nm": max(c["residual_diff_nm"] for c in per),
                "within_1nm": sum(c["residual_diff_nm"] <= 1.0 for c in per),
                "python_aligned": sum(c["python"] == "aligned" for c in per),
                **({"max_c_vs_active_set_nm": max(c["c_vs_active_set_nm"] for c in per),
                    "max_active_set_vs_daqp_nm": max(c["active_set_vs_daqp_nm"] for c in per)}
                   if recipe.name in QP_RECIPES else {})})
    return {"rows": rows, "cases": cases, "n": n, "seed": seed, "recipes": list(recipes)}


@cli_main("c_equivalence.py")
def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=positive_int, default=10, help="random worlds (default 10)")
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the worlds")
    parser.add_argument("--json", type=output_file, default=DEFAULT_JSON, metavar="PATH",
                        help=f"write the results as JSON (default {DEFAULT_JSON})")
    parser.add_argument("--recipes", nargs="+", choices=[r.name for r in RECIPES],
                        default=[r.name for r in RECIPES], help="which recipes (default all)")
    parser.add_argument("--fast", action="store_true", help="one random world (smoke run)")
    args = parser.parse_args(argv)
    n = 1 if is_fast(args.fast) else args.n
    res = run(n, args.seed, args.recipes)
    print(f"## The C step against Python: the paper world and {n} random worlds\n")
    print(markdown_table(res["rows"], ["recipe", "worlds", "steps", "mismatched_steps",
                                       "code_mismatches", "max_abs_error_N", "same_outcome",
                                       "max_residual_diff_nm", "within_1nm",
                                       "max_c_vs_active_set_nm", "max_active_set_vs_daqp_nm",
                                       "python_aligned"],
                         ["recipe", "worlds", "steps replayed", "steps off (1e-9)",
                          "code differences", "max |Δu| [N]", "same outcome (loop on C)",
                          "max Δ true residual, C vs Python [nm]", "within 1 nm",
                          "C vs Python active-set [nm]", "Python active-set vs DAQP [nm]",
                          "aligned (Python)"]))
    write_json(args.json, res)
    print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
