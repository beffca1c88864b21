"""Monte-Carlo alignment sweep: success rate and tact-time percentiles per controller.

Random worlds (misalignment ±1 mm, ±0.5°; base-point and h errors; friction spread) run
through joblib on this machine (``--n-jobs``, ``--backend``), on Ray (``--backend ray``) or on
a Dask cluster (``--scheduler local --n-workers N`` starts one here; ``--scheduler
tcp://HOST:8786`` joins a running scheduler whose workers have visalign_opt installed). Every
finished run is appended to ``--results`` (JSON lines) at once, by this process only;
rerunning the same command after an interruption resumes without redoing finished runs, and
a run whose worker died is redone elsewhere and written once.
"""

import sys
import time
from dataclasses import replace
from pathlib import Path

from visalign_opt._cli_errors import (
    ArgumentParser,
    cli_main,
    joblib_backend,
    n_jobs_int,
    output_dir,
    output_file,
    positive_int,
    seed_int,
)
from visalign_opt.export.recipes import SUFFIX, sweep_task_on
from visalign_opt.metrics import summarise
from visalign_opt.reporting import is_fast, markdown_table, write_json
from visalign_opt.scenarios import CONTROLLERS, random_scenarios
from visalign_opt.sweep import run_sweep, write_parquet

#: the recipes on the C step (visalign_opt.export.recipes): every recipe has one
ON_C = tuple(name + SUFFIX for name in CONTROLLERS)
#: what must agree between a recipe's row on Python and on the C step, world by world
SAME_OUTCOME = ("success", "reason", "cycles", "true_within_tolerance")


def _compute(rows: list[dict], controllers: list[str]) -> list[dict]:
    """Per controller: its runs' summed wall time in their workers [s].

    ``compute_s``: the runs after the machine's commissioning (``task_s``);
    ``commission_s``: the commissionings (a QP run on the recipe's backend: Python for the
    Python recipes, the C step for the ``-c`` ones; paid by a world's first run on
    that backend in a process). Rows resumed from a results file written before these
    existed are not counted.
    """
    out = []
    for name in controllers:
        mine = [r for r in rows if r["controller"] == name and "task_s" in r]
        task = sum(r["task_s"] for r in mine)
        out.append({"controller": name, "timed_runs": len(mine), "compute_s": task,
                    "per_run_s": task / len(mine) if mine else None,
                    "commission_s": sum(r.get("commission_s", 0.0) for r in mine)})
    return out


def _c_vs_python(rows: list[dict], controllers: list[str]) -> list[dict]:
    """Each recipe run on Python and on C (``qp4`` and ``qp4-c``): the rows world by world.

    Same outcome: :data:`SAME_OUTCOME` equal; the true residual's difference in x, y [nm]
    and phi [nrad]; the speed-up of the summed run times after the commissioning (Python / C).
    """
    out = []
    for name in controllers:
        if name + SUFFIX not in controllers:
            continue
        py = {r["scenario"]: r for r in rows if r["controller"] == name}
        on_c = {r["scenario"]: r for r in rows if r["controller"] == name + SUFFIX}
        worlds = sorted(set(py) & set(on_c))
        same = [w for w in worlds if all(py[w].get(k) == on_c[w].get(k) for k in SAME_OUTCOME)]
        diff = [max(abs(py[w]["residual_x_um"] - on_c[w]["residual_x_um"]),
                    abs(py[w]["residual_y_um"] - on_c[w]["residual_y_um"]),
                    abs(py[w]["residual_phi_urad"] - on_c[w]["residual_phi_urad"])) * 1e3
                for w in worlds]
        timed = [w for w in worlds if "task_s" in py[w] and "task_s" in on_c[w]]
        t_py = sum(py[w]["task_s"] for w in timed)
        t_c = sum(on_c[w]["task_s"] for w in timed)
        out.append({"recipe": name, "worlds": len(worlds), "same_outcome": len(same),
                    "max_residual_diff_nm": max(diff) if diff else None,
                    "within_1nm": sum(d <= 1.0 for d in diff),
                    "python_s": t_py, "c_s": t_c,
                    "speedup": t_py / t_c if t_c > 0 else None})
    return out


def _table(summary: list[dict]) -> str:
    """The summary rows as a Markdown table."""
    return markdown_table(summary, ["controller", "runs", "success_rate", "true_success_rate",
                                    "tact_p50_s", "tact_p90_s", "tact_p99_s", "moves_mean",
                                    "one_move_rate", "hold_internal_abs_p90_N",
                                    "hold_internal_abs_p99_N", "hold_drift_p99_um",
                                    "hold_drift_p99_urad"],
                          ["controller", "runs", "success", "true residual in tol",
                           "tact p50 [s]", "tact p90 [s]", "tact p99 [s]", "moves (mean)",
                           "one move", "|nᵀf| after hold p90 [N]", "|nᵀf| p99 [N]",
                           "hold drift p99 [µm]", "[µrad]"])


@cli_main("monte_carlo.py")
def main(argv=None) -> int:
    parser = ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=positive_int, default=1000,
                        help="number of random scenarios (>= 1)")
    parser.add_argument("--seed", type=seed_int, default=0)
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS),
                        choices=[*CONTROLLERS, *ON_C],
                        help="the recipes (default all); a name ending in -c (qp4-c, "
                             "pid3-c ...) runs the recipe's controller step compiled to C "
                             "(visalign_opt.export)")
    parser.add_argument("--n-jobs", type=n_jobs_int, default=-1,
                        help="joblib workers (-1: all cores; not 0)")
    parser.add_argument("--backend", type=joblib_backend, default=None,
                        help="joblib backend (default loky), or ray (Ray tasks: the cluster at "
                             "RAY_ADDRESS, or a local instance of --n-jobs CPUs)")
    parser.add_argument("--scheduler", default=None, metavar="local|ADDRESS",
                        help="run on Dask: 'local' starts a LocalCluster, an address "
                             "(tcp://host:8786) joins a running scheduler")
    parser.add_argument("--n-workers", type=positive_int, default=None,
                        help="worker processes of --scheduler local (default: one per core)")
    parser.add_argument("--results", default="results/monte_carlo.jsonl", type=output_file,
                        help="JSON-lines file the runs are appended to")
    parser.add_argument("--json", default="results/monte_carlo.json", type=output_file,
                        help="summary JSON")
    parser.add_argument("--perturbed", action="store_true",
                        help="each world's plant also off the model: limb stiffness and "
                             "friction x0.5-2, masses x0.7-1.3")
    parser.add_argument("--friction-family", action="store_true",
                        help="each world's guides also a member of the friction family: "
                             "Karnopp-Stribeck or LuGre (pre-sliding), per-carriage spread "
                             "+-30 %%, direction asymmetry, position ripple "
                             "(visalign_opt.sim.friction.draw_friction)")
    parser.add_argument("--uncommissioned", action="store_true",
                        help="the controllers position by the drawing's stage size (default: "
                             "every machine commissioned first, the stage size a known "
                             "rotation measured on it, visalign_opt.scenarios.commission; the "
                             "paper's recipe keeps its datasheet model either way)")
    parser.add_argument("--commissioned", action="store_true",
                        help="the default; kept for old command lines")
    parser.add_argument("--parquet", default=None, type=output_file, metavar="PATH",
                        help="also write the rows as a Parquet table (one row per world and "
                             "controller; needs pyarrow)")
    parser.add_argument("--plots", default=None, type=output_dir, metavar="DIR",
                        help="also draw success, tact and internal force per controller")
    parser.add_argument("--fast", action="store_true", help="a handful of scenarios")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    n = 3 if is_fast(args.fast) else args.n
    scenarios = random_scenarios(n, args.seed, perturbed=args.perturbed,
                                 friction_family=args.friction_family)
    if args.commissioned and args.uncommissioned:
        parser.error("--commissioned and --uncommissioned exclude each other")
    commissioned = not args.uncommissioned
    # a commissioned world's name ends in "c": rows resumed from a results file stay apart
    scenarios = [replace(s, name=f"{s.name}c" if commissioned else s.name,
                         commissioned=commissioned) for s in scenarios]
    items = [(s.to_dict(), c) for s in scenarios for c in args.controllers]
    keys = [f"seed{args.seed}/{s.name}/{c}" for s in scenarios for c in args.controllers]
    t0 = time.perf_counter()
    rows = run_sweep(sweep_task_on, items, keys, results_path=args.results, n_jobs=args.n_jobs,
                     backend=args.backend, scheduler=args.scheduler, n_workers=args.n_workers,
                     progress=not args.no_progress)
    wall = time.perf_counter() - t0
    summary = summarise(rows, controllers=args.controllers)
    print(_table(summary))
    by_law = {}
    if args.friction_family:  # the family's two laws apart
        law = {s.name: s.friction.law for s in scenarios}
        for name in sorted(set(law.values())):
            by_law[name] = summarise([r for r in rows if law[r["scenario"]] == name],
                                     controllers=args.controllers)
            print(f"\nfriction law {name}:\n{_table(by_law[name])}")
    if args.parquet:
        print(f"table: {write_parquet(rows, args.parquet)}")
    if args.plots:
        from visalign_opt.reporting import plot_sweep

        print(f"figure: {plot_sweep(rows, Path(args.plots) / 'sweep.png')}")
    compute = _compute(rows, args.controllers)
    print("\n" + markdown_table(compute, ["controller", "timed_runs", "compute_s", "per_run_s",
                                          "commission_s"],
                                ["controller", "runs timed", "run time, summed [s]",
                                 "per run [s]", "commissioning, summed [s]"]))
    on_c = _c_vs_python(rows, args.controllers)
    if on_c:
        print("\nthe same worlds on Python and on the C step:\n" + markdown_table(
            on_c, ["recipe", "worlds", "same_outcome", "max_residual_diff_nm", "within_1nm",
                   "python_s", "c_s", "speedup"],
            ["recipe", "worlds", "same outcome", "max Δ true residual [nm, nrad]",
             "within 1 nm", "Python [s]", "C [s]", "speed-up"]))
    print(f"\n{len(items)} runs in {wall:.1f} s of wall time (runs finished earlier and "
          "resumed from the results file cost nothing)")
    write_json(args.json, {"summary": summary, "n_scenarios": n, "seed": args.seed,
                           "perturbed": args.perturbed,
                           "friction_family": args.friction_family,
                           "summary_by_friction_law": by_law,
                           "commissioned": commissioned,
                           "wall_s": wall, "compute": compute, "c_vs_python": on_c,
                           "engine": (f"dask:{args.scheduler}" if args.scheduler
                                      else "ray" if args.backend == "ray"
                                      else f"joblib:{args.backend or 'loky'}"),
                           "results_file": args.results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
