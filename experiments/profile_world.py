"""Where a Monte-Carlo world's time goes: the recipes' runs under cProfile, by subsystem.

``--n`` random worlds (commissioned, as ``monte_carlo.py`` runs them) are first commissioned
(a QP run on each recipe's backend, Python or the C step; profiled on its own, one column
per backend), then run with each recipe
(``--controllers``, default ``qp4`` and ``qp4-c``: the QP controller in Python and its step
compiled to C) after one warm-up world (kernels loaded, the C step built and loaded); the
profile's own time per function is summed by subsystem: the plant simulation, the camera
rendering, the mark detection, the planner, the controller (for ``qp4-c`` its ctypes
wrapper, in which the C step's own time is counted), the loop, the set-up and
commissioning, input checks. A built-in's or another package's (numpy's, OpenCV's) time is
charged to the subsystem of this package's function calling it. Profiling slows the Python
parts more than compiled code; the shares, not the seconds, are the finding.

Prints the table and writes ``--json`` (default ``results/profile_world.json``).
"""

from __future__ import annotations

import cProfile
import functools
import pstats
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

from visalign_opt._cli_errors import ArgumentParser, cli_main, output_file, positive_int, seed_int
from visalign_opt.export.recipes import sweep_task_on
from visalign_opt.reporting import is_fast, markdown_table, write_json
from visalign_opt.scenarios import CONTROLLERS, commission, random_scenarios, recipe

DEFAULT_JSON = "results/profile_world.json"
#: subsystem → path fragments of its modules, first match wins (checked in this order)
SUBSYSTEMS = (
    ("controller (C step through ctypes)", ("visalign_opt/export/",)),
    ("controller (Python)", ("visalign_opt/control/controllers/", "visalign_opt/control/allocation",
                             "visalign_opt/control/servo", "visalign_opt/control/reference",
                             "daqp")),
    ("planner", ("visalign_opt/control/trajectory", "casadi")),
    ("camera rendering", ("visalign_opt/vision/render", "visalign_opt/vision/_coverage",
                          "visalign_opt/sim/scene")),
    ("plant simulation", ("visalign_opt/sim/",)),
    ("mark detection", ("visalign_opt/vision/",)),
    ("loop", ("visalign_opt/loop/",)),
    ("set-up and commissioning", ("visalign_opt/setup/", "visalign_opt/scenarios",
                                  "visalign_opt/stage/", "visalign_opt/worlds",
                                  "visalign_opt/params", "visalign_opt/metrics")),
    ("input checks and poses", ("visalign_opt/_validate", "visalign_opt/pose")),
)
OTHER = "other (numpy and Python internals)"
#: the column of the worlds' commissioning on a backend ("python" or "c")
COMMISSIONING = "commissioning ({})"


def _subsystem(filename: str) -> str | None:
    """The subsystem of a profiled function's file; None for a built-in or another package's."""
    path = filename.replace("\\", "/")
    if path.startswith(("~", "<")) or ("visalign_opt/" not in path
                                       and not any(p in path for p in ("casadi", "daqp"))):
        return None
    for name, parts in SUBSYSTEMS:
        if any(p in path for p in parts):
            return name
    return OTHER


def breakdown(stats: pstats.Stats) -> dict[str, float]:
    """Own time per subsystem [s].

    A built-in's or another package's (numpy's, OpenCV's) time is charged, caller by caller,
    to the subsystem of the nearest caller of this package (following each function's
    dominant caller up the profile, to :data:`OTHER` when none is found).
    """
    table = stats.stats  # type: ignore[attr-defined]
    resolved: dict[tuple, str] = {}

    def owner(func: tuple, depth: int = 0) -> str:
        if func in resolved:
            return resolved[func]
        mine = _subsystem(func[0])
        if mine is None:
            callers = table.get(func, (0, 0, 0, 0, {}))[4]
            mine = OTHER
            if callers and depth < 20:
                top = max(callers.items(), key=lambda kv: kv[1][3])[0]
                mine = owner(top, depth + 1)
        resolved[func] = mine
        return mine

    out: dict[str, float] = {name: 0.0 for name, _ in SUBSYSTEMS}
    out[OTHER] = 0.0
    for func, (_, _, own, _, callers) in table.items():
        if _subsystem(func[0]) is not None or not callers:
            out[owner(func)] += own
            continue
        charged = 0.0
        for caller, (_, _, caller_own, _) in callers.items():
            out[owner(caller)] += caller_own
            charged += caller_own
        out[OTHER] += max(own - charged, 0.0)
    return out


def _commission(worlds: list, backend: str) -> None:
    for world in worlds:
        commission(world, backend=backend)


def _runs(items: list[tuple[dict, str]]) -> None:
    for item in items:
        sweep_task_on(item)


def _profiled(work: Callable[[], object]) -> dict:
    """Run ``work`` under cProfile; its wall time and the breakdown."""
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    work()
    prof.disable()
    return {"profiled_wall_s": time.perf_counter() - t0,
            "own_s": breakdown(pstats.Stats(prof))}


def run(n: int, seed: int, controllers: Sequence[str]) -> dict:
    """Profile ``n`` commissioned worlds: their commissioning, then each controller's runs.

    After a warm-up world per controller (kernels, the C step), the worlds' commissioning
    (:func:`~visalign_opt.scenarios.commission`, a QP run on each recipe's backend) is
    profiled on its own, per backend; the controllers' runs then find it cached, as a world's
    second run in a Monte-Carlo worker does.
    """
    worlds = [replace(s, name=f"{s.name}c", commissioned=True)
              for s in random_scenarios(n + 1, seed)]
    for c in controllers:
        sweep_task_on((worlds[0].to_dict(), c))
    backends = dict.fromkeys(recipe(c).backend for c in controllers)  # in order, once each
    per = {COMMISSIONING.format(b): _profiled(functools.partial(_commission, worlds[1:], b))
           for b in backends}
    for c in controllers:
        items = [(w.to_dict(), c) for w in worlds[1:]]
        per[c] = _profiled(functools.partial(_runs, items))
    rows = []
    for name in [*(n for n, _ in SUBSYSTEMS), OTHER]:
        row: dict = {"subsystem": name}
        for c, res in per.items():
            own = res["own_s"]
            row[f"{c}_s"] = own[name]
            row[f"{c}_share"] = own[name] / sum(own.values())
        rows.append(row)
    return {"columns": list(per), "worlds": n, "seed": seed,
            "profiled_wall_s": {c: res["profiled_wall_s"] for c, res in per.items()},
            "rows": rows}


@cli_main("profile_world.py")
def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=positive_int, default=5, help="worlds profiled (default 5)")
    parser.add_argument("--seed", type=seed_int, default=0)
    parser.add_argument("--controllers", nargs="+", default=["qp4", "qp4-c"],
                        choices=[*CONTROLLERS, "qp4-c", "qp3-c"],
                        help="the recipes (default qp4 and qp4-c)")
    parser.add_argument("--json", type=output_file, default=DEFAULT_JSON, metavar="PATH")
    parser.add_argument("--fast", action="store_true", help="one world (smoke run)")
    args = parser.parse_args(argv)
    res = run(1 if is_fast(args.fast) else args.n, args.seed, args.controllers)
    walls = ", ".join(f"{c} {w:.2f} s" for c, w in res["profiled_wall_s"].items())
    print(f"## {res['worlds']} commissioned worlds under the profiler: {walls}\n")
    cols = [k for c in res["columns"] for k in (f"{c}_s", f"{c}_share")]
    heads = [h for c in res["columns"] for h in (f"{c} [s]", f"{c} share")]
    print(markdown_table(res["rows"], ["subsystem", *cols], ["subsystem", *heads]))
    write_json(args.json, res)
    print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
