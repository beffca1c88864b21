"""The paper's world reproduced (Figs. 14 and 15, the vision timing of §5), and ours beside it.

The world (``paper_world``): the marks' midpoint 9.15 mm off the platform's rotation centre
and lenses 0.59 % off their datasheet magnification, so that the paper's recipe — midpoint
misalignment (eqs. 1-5) from datasheet-scaled cameras, three axes (X unpowered), joint PIDs,
quintic references of 0.6 s — measures the paper's start and is left with the paper's
cycle-1 residual. Printed and written:

1. Fig. 14: the recipe with the paper's own (joint-space) tolerance, IK per look against the
   paper's vectors; Fig. 15: the joint control errors of its cycle 2, stick-slip in V counted.
2. §5: detection time per look (both frames) of the paper's flow, NCC, PC and our sub-pixel
   default on this world's frames, as ratios beside the paper's 37 / 661 / 197 ms.
3. Ours (calibrated cameras, exact rigid fit about the rotation centre, minimum-time plan,
   4-axis QP) against the recipe, and the recipe with one of our parts at a time.
4. The tact ratio over ``--seeds`` seeds of the world's camera noise: median and p10.

Run ``python experiments/paper_fig14.py [--seeds 200] [--n-jobs -1] [--fast]``.
"""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from visalign_opt import paper_stage
from visalign_opt._cli_errors import (
    ArgumentParser,
    cli_main,
    n_jobs_int,
    output_dir,
    output_file,
    positive_int,
)
from visalign_opt.reporting import (
    is_fast,
    markdown_table,
    plot_joint_errors,
    plot_joints,
    plot_misalignment,
    write_json,
)
from visalign_opt.scenarios import CONTROLLERS, TUNING, recipe, run_scenario
from visalign_opt.stick_slip import stick_slip
from visalign_opt.worlds import (
    PAPER_IK_AFTER_1_UM,
    PAPER_IK_START_UM,
    paper_tolerance,
    paper_world,
)

#: the paper's §5 detection times per look [ms]: proposed, NC, PC
PAPER_VISION_MS = {"paper": 37.0, "ncc": 661.0, "pc": 197.0}
#: largest joint difference from the paper's IK vectors accepted [µm]
IK_MATCH_UM = 5.0

_PID3 = CONTROLLERS["pid3"]
_QP4 = CONTROLLERS["qp4"]
#: the recipe with one of our parts swapped in at a time, and ours (all held to our tolerance)
VARIANTS = {
    "recipe": _PID3,
    "recipe + calibrated cameras": replace(
        _PID3, name="pid3+cal", nominal_cameras=False,
        description="the paper's recipe, pixels scaled by the calibrated pitch"),
    "recipe + rigid fit about the centre": replace(
        _PID3, name="pid3+fit", paper_misalignment=False,
        description="the paper's recipe, exact rigid fit about the rotation centre"),
    "recipe + our measurement (both)": replace(
        _PID3, name="pid3+meas", nominal_cameras=False, paper_misalignment=False,
        description="the paper's recipe, calibrated cameras and the exact rigid fit"),
    "recipe + our trajectory (minimum time)": replace(
        _PID3, name="pid3+traj", paper_quintic=False,
        description="the paper's recipe, minimum-time moves instead of 0.6 s quintics"),
    "recipe + our controller (4-axis QP)": replace(
        _QP4, name="qp4+recipe", paper_quintic=True, paper_misalignment=True,
        nominal_cameras=True,
        description="the paper's measurement and quintics, driven by the 4-axis QP"),
    "ours": _QP4,
}


def ik_um(pose) -> np.ndarray:
    """IK (U, V, W, X) of a correction from home [µm], as the paper prints it."""
    return paper_stage().inverse(pose, check=False) * 1e6


def look_rows(label: str, result) -> list[dict]:
    """One row per look: measured IK and the true misalignment."""
    rows = []
    for c in result.cycles:
        q = ik_um(c.measured if c.measured is not None else c.true)
        rows.append({"run": label, "look": c.index, "U_um": q[0], "V_um": q[1], "W_um": q[2],
                     "X_um": q[3], "true_dx_um": c.true.x * 1e6, "true_dy_um": c.true.y * 1e6,
                     "true_dphi_urad": c.true.phi * 1e6})
    return rows


def fig14_check(result) -> dict:
    """The recipe's IK at the start and after cycle 1 against the paper's, and its cycles."""
    looks = [ik_um(c.measured)[:3] for c in result.cycles[:2] if c.measured is not None]
    out = {"cycles": result.n_moves, "aligned": bool(result.success)}
    for key, paper, i in (("start", PAPER_IK_START_UM, 0),
                          ("after_cycle1", PAPER_IK_AFTER_1_UM, 1)):
        if i < len(looks):
            diff = looks[i] - np.asarray(paper)
            out[f"ik_{key}_um"] = looks[i].tolist()
            out[f"ik_{key}_diff_um"] = diff.tolist()
            out[f"ik_{key}_within_5um"] = bool(np.all(np.abs(diff) <= IK_MATCH_UM))
    return out


def fig15(result) -> dict:
    """Stick-slip of U, V, W in the recipe's cycle 2 (index 1), the paper's Fig. 15."""
    if len(result.cycles) < 2 or result.cycles[1].traces is None:
        return {}
    tr = result.cycles[1].traces
    return {name: stick_slip(tr.t, tr.q_ref[:, i], tr.encoders[:, i])
            for i, name in enumerate("UVW")}


def vision_timing(results: dict, repeats: int) -> dict:
    """Median detection time per look (both frames) of each method on the runs' frames [ms]."""
    import time

    from visalign_opt.vision import detect_marks

    looks = [c.images for res in results.values() for c in res.cycles if c.images]
    out = {}
    for method in ("paper", "ncc", "pc", "subpixel"):
        times = []
        for images in looks:
            for _ in range(repeats):
                t0 = time.perf_counter()
                for image in images:
                    detect_marks(image, None, method=method)
                times.append(time.perf_counter() - t0)
        out[method] = float(np.median(times) * 1e3)
    return out


def calibration_check(world) -> dict:
    """What a known-move calibration (``calibrate_cameras``) recovers of the world's lenses.

    The stage visits a 3 × 3 × 3 grid (x, y ±0.4 mm, φ ±2 mrad); each pose is taken as the
    encoders give it (the IK rounded to 0.1 µm counts, then the FK), the rings are detected
    in the frames of the true cameras, and each camera's pitch, position and angle are fitted.
    """
    from visalign_opt.pose import Pose2D
    from visalign_opt.scenarios import build_setup, scene_cameras
    from visalign_opt.vision import calibrate_cameras, detect_marks

    stage = paper_stage()
    scene = build_setup(world, "pid3").scene  # pixels as the datasheet says
    grid = [Pose2D(x, y, phi) for x in (-4e-4, 0.0, 4e-4) for y in (-4e-4, 0.0, 4e-4)
            for phi in (-2e-3, 0.0, 2e-3)]
    seen, pixels = [], [[], []]
    for pose in grid:
        counts = np.round(stage.inverse(pose) / 1e-7) * 1e-7
        seen.append(stage.forward(counts))
        for i, image in enumerate(scene.capture(pose).images):
            det = detect_marks(image, scene.specs[i])
            pixels[i].append(det.circle if det.circle is not None else (np.nan, np.nan))
    _, truth = scene_cameras(world)
    out = []
    for cal, true in zip(calibrate_cameras(seen, [np.array(p) for p in pixels]), truth,
                         strict=True):
        out.append({"pitch_over_datasheet": cal.camera.pixel_pitch / 10e-6,
                    "true": world.camera_scale,
                    "scale_error_ppm": (cal.camera.pixel_pitch / true.pixel_pitch - 1) * 1e6,
                    "position_error_um": float(np.hypot(
                        *(np.subtract(cal.camera.position, true.position)))) * 1e6,
                    "rotation_urad": cal.camera.rotation * 1e6,
                    "residual_rms_um": cal.residual_rms * 1e6})
    return {"poses": len(grid), "cameras": out}


def seed_task(seed: int) -> dict:
    """Recipe (paper's and our tolerance) and ours on the paper world with camera seed ``seed``."""
    world = paper_world(seed)
    row = {"seed": seed}
    for key, name, tol in (("recipe_paper_tol", "pid3", paper_tolerance()),
                           ("recipe", "pid3", None), ("ours", "qp4", None)):
        result, m = run_scenario(world, name, tolerance=tol)
        row[key] = {"success": bool(result.success), "moves": result.n_moves,
                    "tact_s": m["tact_s"],
                    "true_in_our_tolerance": bool(
                        result.success and TUNING.tolerance.contains(result.final_true))}
    return row


def seed_summary(rows: list[dict]) -> dict:
    """Tact ratios (recipe / ours) over the seeds: median, p10; ours' one-move share."""
    out = {"seeds": len(rows)}
    ours = [r["ours"] for r in rows]
    out["ours_one_move_rate"] = float(np.mean([o["success"] and o["moves"] == 1 for o in ours]))
    out["ours_true_in_tolerance_rate"] = float(np.mean([o["true_in_our_tolerance"]
                                                        for o in ours]))
    for key in ("recipe_paper_tol", "recipe"):
        both = [r for r in rows if r[key]["success"] and r["ours"]["success"]]
        ratio = np.array([r[key]["tact_s"] / r["ours"]["tact_s"] for r in both])
        out[key] = {"runs_both_aligned": len(both),
                    "ratio_median": float(np.median(ratio)) if ratio.size else None,
                    "ratio_p10": float(np.percentile(ratio, 10)) if ratio.size else None,
                    "moves_mean": float(np.mean([r[key]["moves"] for r in rows])),
                    "two_cycles_rate": float(np.mean([r[key]["moves"] == 2 for r in rows]))}
    return out


@cli_main("paper_fig14.py")
def main(argv=None) -> int:
    parser = ArgumentParser(description=__doc__)
    parser.add_argument("--json", default="results/paper_fig14.json", type=output_file)
    parser.add_argument("--plots", default="results/paper_fig14", type=output_dir)
    parser.add_argument("--seeds", type=positive_int, default=200,
                        help="seeds of the world's camera noise for the tact ratio")
    parser.add_argument("--n-jobs", type=n_jobs_int, default=-1)
    parser.add_argument("--fast", action="store_true", help="4 seeds, one timing repeat")
    args = parser.parse_args(argv)
    fast = is_fast(args.fast)
    world = paper_world(0)

    # 1. Fig. 14 and 15: the recipe with the paper's tolerance
    recipe_run, recipe_m = run_scenario(world, "pid3", tolerance=paper_tolerance(),
                                        keep_images=True)
    check = fig14_check(recipe_run)
    sticks = fig15(recipe_run)
    print("## Fig. 14: the paper's recipe on the paper world (the paper's joint tolerance, 4 µm)")
    print(markdown_table(look_rows("recipe", recipe_run),
                         ["look", "U_um", "V_um", "W_um", "X_um", "true_dx_um", "true_dy_um",
                          "true_dphi_urad"],
                         ["look", "U [µm]", "V [µm]", "W [µm]", "X [µm]", "true dx [µm]",
                          "true dy [µm]", "true dφ [µrad]"]))
    print(f"\npaper: IK at start {PAPER_IK_START_UM}, after cycle 1 {PAPER_IK_AFTER_1_UM} µm, "
          f"two cycles. Here: {check['cycles']} cycles; start within ±{IK_MATCH_UM:g} µm: "
          f"{check.get('ik_start_within_5um')}, after cycle 1: "
          f"{check.get('ik_after_cycle1_within_5um')} (differences "
          f"{np.round(check.get('ik_after_cycle1_diff_um', []), 2).tolist()} µm)")
    print("\n## Fig. 15: joint control errors in cycle 2 (X inactive)")
    print(markdown_table([{"joint": k, **v.summary()} for k, v in sticks.items()],
                         ["joint", "sticks", "stick_time_ms", "longest_stick_ms",
                          "stick_fraction", "slips", "largest_jump_um", "mean_jump_um",
                          "peak_error_um"],
                         ["joint", "sticks", "stuck [ms]", "longest [ms]", "stuck share",
                          "slips", "largest slip [µm]", "mean slip [µm]", "peak error [µm]"]))

    # 3. ours and the one-part swaps, all against our tolerance
    runs, rows = {}, []
    for label, chosen in VARIANTS.items():
        result, m = run_scenario(world, chosen, keep_images=label in ("recipe", "ours"))
        runs[label] = result
        final = result.final_true
        rows.append({"run": label, "aligned": bool(result.success), "moves": result.n_moves,
                     "tact_s": m["tact_s"] if result.success else None,
                     "final_dx_um": final.x * 1e6, "final_dy_um": final.y * 1e6,
                     "final_dphi_urad": final.phi * 1e6,
                     "true_in_tolerance": bool(result.success
                                               and TUNING.tolerance.contains(final))})
    ours_tact = runs["ours"].tact["total"]
    for r in rows:
        r["x_ours"] = r["tact_s"] / ours_tact if r["tact_s"] else None
    print("\n## Ours beside the recipe, one part swapped in at a time (tolerance 1 µm / 5 µrad; "
          "the residual is the true one after the 1.2 s hold)")
    print(markdown_table(rows, ["run", "aligned", "moves", "tact_s", "x_ours", "final_dx_um",
                                "final_dy_um", "final_dphi_urad", "true_in_tolerance"],
                         ["run", "aligned", "moves", "tact [s]", "× ours", "dx [µm]",
                          "dy [µm]", "dφ [µrad]", "true in tol"]))
    paper_ratio = recipe_run.tact["total"] / ours_tact
    print(f"\nrecipe with the paper's tolerance: {recipe_run.tact['total']:.3f} s in "
          f"{recipe_run.n_moves} cycles = {paper_ratio:.2f}× ours ({ours_tact:.3f} s, "
          f"{runs['ours'].n_moves} move)")

    # 2. §5 vision timing on this world's frames
    timing = vision_timing({"recipe": recipe_run, "ours": runs["ours"]}, 1 if fast else 5)
    vision_rows = [{"method": k, "ms": v, "x_paper_flow": v / timing["paper"],
                    "paper_ms": PAPER_VISION_MS.get(k),
                    "paper_x": (PAPER_VISION_MS[k] / PAPER_VISION_MS["paper"]
                                if k in PAPER_VISION_MS else None)} for k, v in timing.items()]
    print("\n## §5: detection time per look (two frames), this machine vs the paper's")
    print(markdown_table(vision_rows, ["method", "ms", "x_paper_flow", "paper_ms", "paper_x"],
                         ["method", "here [ms]", "× paper flow", "paper [ms]",
                          "paper: × proposed"]))

    calibration = calibration_check(world)
    print("\n## The lenses' scale recovered by a known-move calibration (27 poses)")
    print(markdown_table([{"camera": i + 1, **c} for i, c in enumerate(calibration["cameras"])],
                         ["camera", "pitch_over_datasheet", "true", "scale_error_ppm",
                          "position_error_um", "rotation_urad", "residual_rms_um"],
                         ["camera", "fitted pitch / datasheet", "true", "scale error [ppm]",
                          "position error [µm]", "rotation [µrad]", "fit RMS [µm]"]))

    # 4. the tact ratio over the world's camera noise
    from joblib import Parallel, delayed

    n_seeds = 4 if fast else args.seeds
    seed_rows = Parallel(n_jobs=args.n_jobs)(delayed(seed_task)(s) for s in range(n_seeds))
    seeds = seed_summary(seed_rows)
    print(f"\n## Over {n_seeds} seeds of the camera noise: recipe tact / ours")
    print(markdown_table([{"recipe tolerance": k, **seeds[k]}
                          for k in ("recipe_paper_tol", "recipe")],
                         ["recipe tolerance", "runs_both_aligned", "ratio_median", "ratio_p10",
                          "moves_mean", "two_cycles_rate"],
                         ["recipe", "both aligned", "ratio median", "ratio p10",
                          "recipe moves (mean)", "recipe in 2 cycles"]))
    print(f"ours: one move {seeds['ours_one_move_rate']:.1%}, true residual after the hold in "
          f"tolerance {seeds['ours_true_in_tolerance_rate']:.1%}")

    out = Path(args.plots)
    plot_joints(recipe_run, out / "fig14_recipe_joints.png",
                title=f"paper world: {CONTROLLERS['pid3']}")
    plot_joints(runs["ours"], out / "fig14_ours_joints.png", title=f"paper world: {_QP4}")
    plot_misalignment({"recipe (paper tolerance)": recipe_run, "ours": runs["ours"]},
                      out / "fig14_misalignment.png")
    if recipe_run.cycles[1].traces is not None:
        plot_joint_errors(recipe_run.cycles[1].traces, out / "fig15_cycle2_joint_errors.png",
                          sticks={i: v.sticks for i, v in enumerate(sticks.values())},
                          title="paper world, recipe, cycle 2: reference − encoder (X inactive)")
    write_json(args.json, {
        "world": world.to_dict(), "fig14": check,
        "fig14_looks": look_rows("recipe", recipe_run),
        "fig14_tact_s": recipe_run.tact["total"], "fig14_metrics": recipe_m,
        "fig15_cycle2": {k: {**v.summary(), "sticks_s": v.sticks, "jumps_um":
                             [j * 1e6 for j in v.jumps]} for k, v in sticks.items()},
        "variants": rows, "variant_recipes": {k: str(recipe(v)) for k, v in VARIANTS.items()},
        "ratio_recipe_paper_tolerance_vs_ours": paper_ratio,
        "vision_ms_per_look": vision_rows, "calibration": calibration, "seeds": seeds,
        "seed_rows": seed_rows,
        "paper_ik_start_um": PAPER_IK_START_UM, "paper_ik_after_cycle1_um": PAPER_IK_AFTER_1_UM,
        "fast": fast})
    return 0


if __name__ == "__main__":
    sys.exit(main())
