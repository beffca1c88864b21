"""The degraded stage: the QP controller on three axes with each drive failed in turn.

One recipe per failed drive, ``qp3-U`` … ``qp3-X`` (the QP controller of recipe ``qp3`` with
that drive unpowered, back-driven through its limb), on the same random worlds, each machine
commissioned first (as every Monte Carlo world is by default), one period of drive delay.
``--before N`` also runs each recipe on the first N of the worlds without the failed-drive
stiction dither (the controller as it was: no stiction treatment without a null space), as
``qp3-U-before`` …

Prints, per recipe: success, the share whose true residual after the hold is in tolerance,
one-move landings, tact p50 / p90; writes ``--json`` (and appends every run to ``--results``,
so that an interrupted run resumes).
"""

import sys
import time
from collections.abc import Callable
from dataclasses import replace
from functools import partial
from typing import Any

from visalign_opt._cli_errors import (
    ArgumentParser,
    cli_main,
    n_jobs_int,
    nonnegative_int,
    output_file,
    positive_int,
    seed_int,
)
from visalign_opt.metrics import summarise
from visalign_opt.reporting import is_fast, markdown_table, write_json
from visalign_opt.scenarios import (
    CONTROLLERS,
    ControllerRecipe,
    Scenario,
    random_scenarios,
    run_scenario,
)
from visalign_opt.stage.geometry import JOINT_NAMES
from visalign_opt.sweep import run_sweep

#: the 3-axis QP recipe's controller factory (``qp3``: failed drives from the unpowered axes)
QP_FACTORY: Callable[..., Any] = CONTROLLERS["qp3"].controller


def degraded_recipe(drive: str, *, dither: bool = True) -> ControllerRecipe:
    """The QP recipe with ``drive`` failed (``dither=False``: no failed-drive dither)."""
    name = f"qp3-{drive}" if dither else f"qp3-{drive}-before"
    factory = QP_FACTORY if dither else partial(QP_FACTORY, failed_drive_dither=False)
    what = "with" if dither else "without"
    return ControllerRecipe(name, f"RedundantQPController with {drive} failed (3 axes), "
                            f"{what} the failed-drive dither", 3, factory, unpowered=(drive,))


def degraded_task(item: tuple[dict[str, Any], str, bool]) -> dict[str, Any]:
    """One run (picklable): ``(scenario dict, failed drive, dither)`` → metrics row."""
    scenario_dict, drive, dither = item
    chosen = degraded_recipe(drive, dither=dither)
    _, row = run_scenario(Scenario.from_dict(scenario_dict), chosen)
    return {"scenario": scenario_dict["name"], "controller": chosen.name, **row}


@cli_main("degraded.py")
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=positive_int, default=200,
                        help="random worlds per failed drive (>= 1)")
    parser.add_argument("--seed", type=seed_int, default=0)
    parser.add_argument("--drives", nargs="+", default=list(JOINT_NAMES),
                        choices=list(JOINT_NAMES), help="the drives failed, one at a time")
    parser.add_argument("--before", type=nonnegative_int, default=0, metavar="N",
                        help="also run each recipe without the failed-drive dither on the "
                             "first N worlds (default 0: not)")
    parser.add_argument("--n-jobs", type=n_jobs_int, default=-1,
                        help="joblib workers (-1: all cores; not 0)")
    parser.add_argument("--perturbed", action="store_true",
                        help="each world's plant also off the model (as the Monte Carlo's)")
    parser.add_argument("--friction-family", action="store_true",
                        help="each world's guides also drawn from the friction family (as the "
                             "Monte Carlo's: Karnopp-Stribeck or LuGre, per-carriage spread, "
                             "direction asymmetry, ripple)")
    parser.add_argument("--results", default="results/degraded.jsonl", type=output_file,
                        help="JSON-lines file the runs are appended to")
    parser.add_argument("--json", default="results/degraded.json", type=output_file,
                        help="summary JSON")
    parser.add_argument("--fast", action="store_true", help="a handful of worlds")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    n = 1 if is_fast(args.fast) else args.n
    n_before = min(args.before, n)
    worlds = [replace(s, name=f"{s.name}c", commissioned=True)
              for s in random_scenarios(n, args.seed, perturbed=args.perturbed,
                                        friction_family=args.friction_family)]
    items = [(s.to_dict(), d, v) for d in args.drives
             for v, chosen in ((True, worlds), (False, worlds[:n_before])) for s in chosen]
    keys = [f"seed{args.seed}/{s['name']}/{degraded_recipe(d, dither=v).name}"
            for s, d, v in items]
    t0 = time.perf_counter()
    rows = run_sweep(degraded_task, items, keys, results_path=args.results, n_jobs=args.n_jobs,
                     progress=not args.no_progress)
    wall = time.perf_counter() - t0
    names = list(dict.fromkeys(r["controller"] for r in rows))
    summary = summarise(rows, controllers=names)
    print(markdown_table(summary, ["controller", "runs", "success_rate", "true_success_rate",
                                   "one_move_rate", "tact_p50_s", "tact_p90_s",
                                   "moves_mean"],
                         ["recipe", "runs", "success", "true residual in tol", "one move",
                          "tact p50 [s]", "tact p90 [s]", "moves (mean)"]))
    print(f"\n{len(items)} runs in {wall:.1f} s of wall time")
    write_json(args.json, {"summary": summary, "n_scenarios": n, "seed": args.seed,
                           "drives": args.drives, "n_before": n_before, "commissioned": True,
                           "perturbed": args.perturbed, "friction_family": args.friction_family,
                           "wall_s": wall, "results_file": args.results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
