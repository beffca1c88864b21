"""The paper's Fig. 14 alignment reproduced on the simulated stage, next to ours.

Start: IK (U, V, W) = (132.4, −592.6, −1367.6) µm (Δx 750 µm, Δy 25 µm, Δφ ≈ −8.2 mrad).
The paper's recipe: three axes (X not active), joint PIDs, quintic references with rise time
0.6 s, look-and-move until aligned; it reported (U, V, W) = (−73.4, −3.5, 66.5) µm after the
first cycle and two cycles in all. Ours: the 4-axis QP controller with minimum-time moves.
Prints a table, the fastest tact any one-move alignment of this world could have (and so the
largest possible speed-up over the paper's recipe), writes JSON and Fig. 14/15-style figures.
"""

import sys
from pathlib import Path

from visalign_opt import paper_stage
from visalign_opt._cli_errors import ArgumentParser, cli_main, output_dir, output_file
from visalign_opt.reporting import markdown_table, plot_joints, plot_misalignment, write_json
from visalign_opt.scenarios import CONTROLLERS, TUNING, Scenario, run_scenario

PAPER_IK_START_UM = (132.4, -592.6, -1367.6)
PAPER_IK_AFTER_1_UM = (-73.4, -3.5, 66.5)


def one_move_floor(result) -> float:
    """Shortest tact any one-move alignment of this world could have [s].

    Two frames, the first look's vision and planning, the planned (minimum-time) move, one rest
    window to see the stage still, and the last look's vision; no settling at all.
    """
    first, last = result.cycles[0], result.cycles[-1]
    return (2 * first.timing["capture"] + first.timing["vision"] + first.timing["planning"]
            + first.timing["motion"] + TUNING.qp_rest_window + last.timing["vision"])


@cli_main("paper_fig14.py")
def main(argv=None) -> int:
    parser = ArgumentParser(description=__doc__)
    parser.add_argument("--json", default="results/paper_fig14.json", type=output_file)
    parser.add_argument("--plots", default="results/paper_fig14", type=output_dir)
    parser.add_argument("--fast", action="store_true",
                        help="accepted for uniformity: the two runs take a few seconds anyway")
    args = parser.parse_args(argv)
    stage = paper_stage()
    rows, runs = [], {}
    for name in ("pid3", "qp4"):
        result, m = run_scenario(Scenario("fig14"), name)
        runs[name] = result
        for c in result.cycles:
            d = c.measured if c.measured is not None else c.true
            q = stage.inverse(d, check=False) * 1e6
            rows.append({"controller": name, "look": c.index, "U_um": q[0], "V_um": q[1],
                         "W_um": q[2], "X_um": q[3], "true_dx_um": c.true.x * 1e6,
                         "true_dy_um": c.true.y * 1e6, "true_dphi_urad": c.true.phi * 1e6,
                         "tact_so_far_s": None})
        rows[-1]["tact_so_far_s"] = m["tact_s"]
    print(markdown_table(rows, ["controller", "look", "U_um", "V_um", "W_um", "X_um",
                                "true_dx_um", "true_dy_um", "true_dphi_urad", "tact_so_far_s"],
                         ["controller", "look", "U [µm]", "V [µm]", "W [µm]", "X [µm]",
                          "true dx [µm]", "true dy [µm]", "true dφ [µrad]", "tact [s]"]))
    print(f"\npaper: IK at start {PAPER_IK_START_UM} µm, after cycle 1 {PAPER_IK_AFTER_1_UM} µm,"
          " two cycles; its stage and friction are not ours, so after-cycle values differ.")
    floor = one_move_floor(runs["qp4"])
    paper_tact = runs["pid3"].tact["total"]
    print(f"fastest conceivable one-move alignment of this world: {floor:.3f} s, so the paper's "
          f"recipe ({paper_tact:.3f} s, {runs['pid3'].n_moves} move(s)) can be at most "
          f"{paper_tact / floor:.2f}x slower than one move with these cameras and motion limits")
    out = Path(args.plots)
    for name, res in runs.items():
        plot_joints(res, out / f"fig14_{name}_joints.png", title=f"{name}: {CONTROLLERS[name]}")
    plot_misalignment(runs, out / "fig14_misalignment.png")
    tact = {k: r.tact for k, r in runs.items()}
    write_json(args.json, {"rows": rows, "tact": tact,
                           "paper_ik_start_um": PAPER_IK_START_UM,
                           "paper_ik_after_cycle1_um": PAPER_IK_AFTER_1_UM,
                           "aligned": {k: r.success for k, r in runs.items()},
                           "one_move_floor_s": floor,
                           "largest_possible_speedup": paper_tact / floor,
                           "speedup_qp4_vs_paper": (tact["pid3"]["total"] / tact["qp4"]["total"]
                                                    if all(r.success for r in runs.values())
                                                    else None)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
