"""Where the fourth axis pays: each family of ``visalign_opt.worlds.FAMILIES``, measured.

Every variant of a family (payload, backlash with and without preload, process forces, a
failed drive, geometry errors) runs on the Fig. 14 start and ``--worlds`` random
misalignments, with the family's recipes: the 4-axis QP, the 3-axis QP (X failed), the
joint-PID baselines (the paper's 3-axis recipe and the naive 4-axis one) and, for the drive
failure, the stages with one drive lost. Per variant and recipe: the share aligned, in one
move and with the true residual after the hold in tolerance; median tact and planned motion;
internal force during the moves and after the hold; the worst true error during the hold.
Prints a table per family, writes ``results/fourth_axis.json`` and a one-page summary,
``results/fourth_axis.md``, whose verdict lines are computed from the numbers.

Run ``python experiments/fourth_axis.py [--worlds 4] [--n-jobs -1] [--fast]``.
"""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from visalign_opt._cli_errors import (
    ArgumentParser,
    cli_main,
    n_jobs_int,
    output_file,
    positive_int,
)
from visalign_opt.exceptions import VisalignError
from visalign_opt.reporting import is_fast, markdown_table, write_json
from visalign_opt.scenarios import recipe, run_scenario
from visalign_opt.worlds import FAMILIES, family_worlds

COLUMNS = ["variant", "recipe", "runs", "aligned", "one_move", "true_in_tol", "tact_p50_s",
           "motion_p50_ms", "peak_internal_p50_N", "hold_internal_abs_p90_N",
           "hold_peak_error_p90_um", "residual_p90_um"]
HEADERS = ["variant", "recipe", "runs", "aligned", "one move", "true in tol", "tact p50 [s]",
           "motion p50 [ms]", "peak |nᵀf| p50 [N]", "|nᵀf| after hold p90 [N]",
           "hold peak error p90 [µm]", "residual after hold p90 [µm]"]


def run_one(item):
    """One world with one recipe → a row (an ``error`` when the recipe cannot run at all)."""
    family, world, chosen = item
    variant = world.name.split(" / ")[0]
    row = {"family": family, "variant": variant, "world": world.name,
           "recipe": recipe(chosen).name}
    try:
        _, m = run_scenario(world, chosen)
    except VisalignError as err:  # e.g. two drives left for three degrees of freedom
        return {**row, "error": f"{type(err).__name__}: {err}"}
    return {**row, **m}


def _pct(values, q):
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.percentile(values, q)) if values else None


def summarise(rows):
    """Per (family, variant, recipe): shares and percentiles over the worlds."""
    groups = {}
    for r in rows:
        groups.setdefault((r["family"], r["variant"], r["recipe"]), []).append(r)
    out = []
    for (family, variant, name), mine in groups.items():
        errors = sorted({r["error"] for r in mine if "error" in r})
        ran = [r for r in mine if "error" not in r]
        ok = [r for r in ran if r["success"]]
        n = len(mine)
        out.append({
            "family": family, "variant": variant, "recipe": name, "runs": n,
            "cannot_run": errors[0] if errors else None,
            "aligned": len(ok) / n, "one_move": sum(r["cycles"] == 1 for r in ok) / n,
            "true_in_tol": sum(bool(r["true_within_tolerance"]) for r in ran) / n,
            "tact_p50_s": _pct([r["tact_s"] for r in ok], 50),
            "motion_p50_ms": _pct([r["tact_motion_s"] * 1e3 for r in ok], 50),
            "peak_internal_p50_N": _pct([r.get("peak_internal_N") for r in ran], 50),
            "hold_internal_abs_p90_N": _pct([abs(r["hold_final_internal_N"]) for r in ok
                                             if "hold_final_internal_N" in r], 90),
            "hold_peak_error_p90_um": _pct([r.get("hold_peak_error_um") for r in ok], 90),
            "residual_p90_um": _pct([r["residual_xy_um"] for r in ok], 90),
        })
    return out


def _row(summary, family, variant, name):
    for s in summary:
        if (s["family"], s["variant"], s["recipe"]) == (family, variant, name):
            return s
    return None


def _f(value, fmt=".3g", unit=""):
    return "n/a" if value is None else f"{value:{fmt}}{unit}"


def _payload(summary):
    heavy = FAMILIES["payload"].variants[0].name
    q4, q3, p4, p3 = (_row(summary, "payload", heavy, n) for n in ("qp4", "qp3", "pid4", "pid3"))
    if not (q4 and q3 and p3 and p4):
        return None
    return (f"**Payload.** {heavy}: the 4-axis QP's planned move takes "
            f"{_f(q4['motion_p50_ms'], '.1f', ' ms')} (median) against "
            f"{_f(q3['motion_p50_ms'], '.1f', ' ms')} on three axes, its tact "
            f"{_f(q4['tact_p50_s'], '.3f', ' s')} against {_f(q3['tact_p50_s'], '.3f', ' s')}; "
            f"aligned in one move {q4['one_move']:.0%} vs {q3['one_move']:.0%}. The joint-PID "
            f"baselines: the paper's 3-axis recipe aligned {p3['aligned']:.0%} (tact "
            f"{_f(p3['tact_p50_s'], '.3f', ' s')}, peak |nᵀf| "
            f"{_f(p3['peak_internal_p50_N'], '.0f')} N), the naive 4-axis PID "
            f"{p4['aligned']:.0%} ({_f(p4['tact_p50_s'], '.3f', ' s')}, peak |nᵀf| "
            f"{_f(p4['peak_internal_p50_N'], '.0f')} N).")


def _backlash(summary):
    def shares(row):
        return f"{row['one_move']:.0%} / {row['true_in_tol']:.0%}"

    parts = []
    for b in (1, 2, 3):
        pre = _row(summary, "backlash", f"backlash {b} µm, preload 30 N", "qp4")
        none = _row(summary, "backlash", f"backlash {b} µm", "qp4")
        three = _row(summary, "backlash", f"backlash {b} µm", "qp3")
        if pre and none and three:
            parts.append(f"{b} µm: {shares(pre)} with the preload, {shares(none)} without, "
                         f"{shares(three)} on three axes")
    return ("**Backlash** (one move / true residual in tolerance after the hold). "
            + "; ".join(parts) + ". The preload is held as internal force, which a 3-axis "
            "stage has no way to hold; without it the 4-axis stage's relief moves the platform "
            "through the play in the hold.") if parts else None


def _process_force(summary):
    labels = {"qp4": "4-axis QP", "qp3": "3-axis QP", "pid4": "4-axis PID",
              "pid3": "paper's recipe"}
    parts = []
    for v in FAMILIES["process force"].variants:
        rows = {n: _row(summary, "process force", v.name, n) for n in labels}
        cells = [f"{labels[n]} {r['true_in_tol']:.0%}, "
                 f"{_f(r['hold_peak_error_p90_um'], '.2f', ' µm')}" for n, r in rows.items() if r]
        if cells:
            parts.append(f"{v.name}: " + "; ".join(cells))
    return ("**Process force** (true residual in tolerance after the hold, peak error in the "
            "hold p90). " + ". ".join(parts) + ". Where the joint PIDs' carriages stick, "
            "friction holds the platform against a small ripple; the QP's dither and relief "
            "keep them sliding, so it moves more in the hold.") if parts else None


def _drive_failure(summary):
    parts = []
    for r in FAMILIES["drive failure"].recipes:
        s = _row(summary, "drive failure", "one drive failed", recipe(r).name)
        if s and s["cannot_run"]:
            parts.append(f"{s['recipe']}: cannot run ({s['cannot_run']})")
        elif s:
            parts.append(f"{s['recipe']}: aligned {s['aligned']:.0%}, tact p50 "
                         f"{_f(s['tact_p50_s'], '.3f')} s")
    return ("**Drive failure.** " + "; ".join(parts) + ".") if parts else None


def _geometry(summary):
    parts = []
    for v in FAMILIES["geometry"].variants:
        q4, p4 = (_row(summary, "geometry", v.name, n) for n in ("qp4", "pid4"))
        if q4 and p4:
            parts.append(f"{v.name}: |nᵀf| after the hold p90 "
                         f"{_f(q4['hold_internal_abs_p90_N'], '.2f')} N (4-axis QP) vs "
                         f"{_f(p4['hold_internal_abs_p90_N'], '.0f')} N (naive 4-axis PID), "
                         f"peak during the moves {_f(q4['peak_internal_p50_N'], '.0f')} vs "
                         f"{_f(p4['peak_internal_p50_N'], '.0f')} N")
    return ("**Geometry errors.** " + "; ".join(parts) + ". The QP's internal force during "
            "the moves is its stiction dither, the same on every variant; a 3-axis stage has "
            "no internal force to manage (its X limb is passive).") if parts else None


def verdicts(summary):
    """One measured sentence per family: what the fourth axis changes, or that it does not."""
    lines = (f(summary) for f in (_payload, _backlash, _process_force, _drive_failure,
                                  _geometry))
    return [line for line in lines if line]


def markdown_page(summary, n_worlds):
    """The one-page summary: the verdicts, then one table per family."""
    out = ["# Where the fourth axis pays: measured on the simulated stage", "",
           f"Each variant on the Fig. 14 start and {n_worlds} random misalignments; the residual "
           "is the true one after the 1.2 s hold, measured by a final look; tolerance 1 µm / "
           "5 µrad. Generated by `python experiments/fourth_axis.py`.", ""]
    out += [f"- {line}" for line in verdicts(summary)]
    for name, family in FAMILIES.items():
        out += ["", f"## {name}", "", family.question, ""]
        rows = [s for s in summary if s["family"] == name]
        out.append(markdown_table(rows, COLUMNS, HEADERS))
        cannot = {s["recipe"]: s["cannot_run"] for s in rows if s["cannot_run"]}
        for k, v in cannot.items():
            out.append(f"\n{k}: cannot run — {v}")
    return "\n".join(out) + "\n"


@cli_main("fourth_axis.py")
def main(argv=None) -> int:
    parser = ArgumentParser(description=__doc__)
    parser.add_argument("--worlds", type=positive_int, default=4,
                        help="random misalignments per variant, besides the Fig. 14 start")
    parser.add_argument("--families", nargs="+", choices=list(FAMILIES), default=list(FAMILIES))
    parser.add_argument("--n-jobs", type=n_jobs_int, default=-1)
    parser.add_argument("--json", default="results/fourth_axis.json", type=output_file)
    parser.add_argument("--md", default="results/fourth_axis.md", type=output_file)
    parser.add_argument("--fast", action="store_true",
                        help="the first variant of each family, on the Fig. 14 start only")
    args = parser.parse_args(argv)
    fast = is_fast(args.fast)
    n_worlds = 0 if fast else args.worlds
    families = {name: replace(FAMILIES[name], variants=FAMILIES[name].variants[:1]) if fast
                else FAMILIES[name] for name in args.families}
    items = [(name, world, chosen) for name, family in families.items()
             for world in family_worlds(family, n_worlds) for chosen in family.recipes]
    rows = Parallel(n_jobs=args.n_jobs)(delayed(run_one)(item) for item in items)
    summary = summarise(rows)
    for name in args.families:
        print(f"\n## {name}: {FAMILIES[name].question}")
        print(markdown_table([s for s in summary if s["family"] == name], COLUMNS, HEADERS))
    page = markdown_page(summary, n_worlds)
    print("\n" + "\n".join(f"- {line}" for line in verdicts(summary)))
    write_json(args.json, {"summary": summary, "rows": rows, "worlds_per_variant": n_worlds + 1,
                           "families": {k: f.question for k, f in families.items()},
                           "fast": fast})
    Path(args.md).parent.mkdir(parents=True, exist_ok=True)
    Path(args.md).write_text(page, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
