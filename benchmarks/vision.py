"""Vision benchmark: every detector on the same random frames, time and accuracy.

Cases (each with its own random frames, 640x480, the paper's marks):

- ``separate``, ``in_hole``, ``touching``: nominal conditions — illumination gradient up to
  30 % across the frame, vignetting 5-15 %, blur σ 1 px, noise σ 5-7 grey levels; the cross
  within ±3° of the pixel axes;
- ``harsh``: separate marks, noise σ 10, gradient up to 60 %, vignetting 25 %, blur σ 1.3;
- ``rotated``: separate marks under nominal conditions, the cross at any angle in [0°, 90°).

For each method and case: how many frames gave each mark, the median time per frame
(single thread, ``cv2.setNumThreads(1)``) and the RMS and largest error against the
renderer's ground truth.

Run ``python benchmarks/vision.py [--json PATH] [--fast]`` or, from a source checkout,
``visalign bench vision``; writes ``results/vision_benchmark.json`` by default, and a smoke run
(``--fast`` or VISALIGN_FAST=1) ``results/vision_benchmark_fast.json``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.reporting import markdown_table, write_json
from visalign_opt.vision import METHODS, MarkSpec, detect_marks, overlap_case, render_marks

CASES = ("separate", "in_hole", "touching", "harsh", "rotated")
SHAPE = (480, 640)
DEFAULT_JSON = "results/vision_benchmark.json"
FAST_JSON = "results/vision_benchmark_fast.json"  # a smoke run never overwrites the evidence

Frame = tuple[np.ndarray, Any]


def _nominal(rng: np.random.Generator) -> dict[str, Any]:
    return {"gradient": (rng.uniform(-0.3, 0.3), rng.uniform(-0.15, 0.15)),
            "vignetting": rng.uniform(0.05, 0.15), "blur_sigma": 1.0,
            "noise_sigma": rng.uniform(5.0, 7.0)}


def _harsh(rng: np.random.Generator) -> dict[str, Any]:
    return {"gradient": (rng.choice([-0.6, 0.6]), rng.uniform(-0.25, 0.25)),
            "vignetting": 0.25, "blur_sigma": 1.3, "noise_sigma": 10.0}


def _small_angle(rng: np.random.Generator) -> float:
    return math.radians(rng.uniform(-3.0, 3.0))


def _layout(case: str, spec: MarkSpec, rng: np.random.Generator
            ) -> tuple[tuple[float, float], tuple[float, float], float]:
    """Random ring centre, cross centre and cross angle for a case."""
    ro, e = spec.ring_outer_radius, spec.cross_extent
    h, w = SHAPE
    while True:
        angle = rng.uniform(0, 0.5 * math.pi) if case == "rotated" else _small_angle(rng)
        if case in ("separate", "harsh", "rotated"):
            ring = (rng.uniform(ro + 10, ro + 100), rng.uniform(ro + 10, h - ro - 11))
            cross = (rng.uniform(w - e - 150, w - e - 12), rng.uniform(e + 10, h - e - 11))
        elif case == "in_hole":
            ring = (rng.uniform(ro + 10, w - ro - 11), rng.uniform(ro + 10, h - ro - 11))
            r, t = rng.uniform(0, 20), rng.uniform(0, 2 * math.pi)
            cross = (ring[0] + r * math.cos(t), ring[1] + r * math.sin(t))
        else:  # touching
            ring = (rng.uniform(ro + 10, ro + 120), rng.uniform(ro + 10, h - ro - 11))
            d, t = rng.uniform(ro - 15, ro + 45), rng.uniform(-1.0, 1.0)
            cross = (ring[0] + d * math.cos(t), ring[1] + d * math.sin(t))
        inside = e + 3 <= cross[0] <= w - e - 4 and e + 3 <= cross[1] <= h - e - 4
        want = "separate" if case in ("harsh", "rotated") else case
        if inside and overlap_case(spec, ring, cross, angle) == want:
            return ring, cross, angle


def make_frames(case: str, n: int, spec: MarkSpec, seed: int) -> list[Frame]:
    """``n`` random frames of a case with their ground truth."""
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(n):
        ring, cross, angle = _layout(case, spec, rng)
        cond = _harsh(rng) if case == "harsh" else _nominal(rng)
        frames.append(render_marks(spec, circle=ring, cross=cross, cross_angle=angle,
                                   shape=SHAPE, rng=rng, **cond))
    return frames


def _stats(errors: list[float]) -> tuple[float | None, float | None]:
    if not errors:
        return None, None
    e = np.asarray(errors)
    return float(np.sqrt(np.mean(e**2))), float(e.max())


def evaluate(method: str, frames: Sequence[Frame], spec: MarkSpec,
             clock: Callable[[], float] = time.perf_counter) -> dict[str, Any]:
    """Run one method on the frames; times [ms] and errors [px, deg] against the truth."""
    times, ring_err, cross_err, ang_err = [], [], [], []
    statuses: dict[str, int] = {}
    for img, truth in frames:
        t0 = clock()
        det = detect_marks(img, spec, method=method)
        times.append((clock() - t0) * 1e3)
        statuses[det.status] = statuses.get(det.status, 0) + 1
        if det.circle is not None:
            ring_err.append(math.dist(det.circle, truth.circle))
        if det.cross is not None:
            cross_err.append(math.dist(det.cross, truth.cross))
            d = (det.cross_angle - truth.cross_angle + math.pi / 4) % (math.pi / 2) - math.pi / 4
            ang_err.append(math.degrees(abs(d)))
    ring_rms, ring_max = _stats(ring_err)
    cross_rms, cross_max = _stats(cross_err)
    ang_rms, ang_max = _stats(ang_err)
    return {"method": method, "frames": len(frames), "statuses": statuses,
            "ring_found": len(ring_err), "cross_found": len(cross_err),
            "median_ms": float(np.median(times)), "p90_ms": float(np.percentile(times, 90)),
            "ring_rms_px": ring_rms, "ring_max_px": ring_max,
            "cross_rms_px": cross_rms, "cross_max_px": cross_max,
            "angle_rms_deg": ang_rms, "angle_max_deg": ang_max}


def _both(r: dict[str, Any]) -> float:
    """RMS error over both marks [px]: sqrt((ring_rms² + cross_rms²) / 2)."""
    if r["ring_rms_px"] is None or r["cross_rms_px"] is None:
        return math.inf
    return math.sqrt(0.5 * (r["ring_rms_px"] ** 2 + r["cross_rms_px"] ** 2))


def _checks(res: dict[str, dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """The issue's targets, measured."""
    def g(case: str, method: str, key: str) -> float:
        v = res[case][method][key]
        return math.inf if v is None else v

    out: dict[str, Any] = {}
    sp = "subpixel"
    for case in ("separate", "in_hole", "touching"):
        worst_rms = max(g(case, sp, "ring_rms_px"), g(case, sp, "cross_rms_px"))
        worst_max = max(g(case, sp, "ring_max_px"), g(case, sp, "cross_max_px"))
        out[f"{case}_rms_px"] = {"value": worst_rms, "target": 0.02, "ok": worst_rms <= 0.02}
        out[f"{case}_max_px"] = {"value": worst_max, "target": 0.05, "ok": worst_max <= 0.05}
    harsh = max(g("harsh", sp, "ring_rms_px"), g("harsh", sp, "cross_rms_px"))
    out["harsh_rms_px"] = {"value": harsh, "target": 0.04, "ok": harsh <= 0.04}
    ang = max(g(c, sp, "angle_rms_deg") for c in CASES if c in res)
    out["angle_rms_deg"] = {"value": ang, "target": 0.05, "ok": ang <= 0.05}
    t_sep, t_touch = g("separate", sp, "median_ms"), g("touching", sp, "median_ms")
    out["time_separate_ms"] = {"value": t_sep, "target": 3.0, "ok": t_sep <= 3.0}
    out["time_touching_ms"] = {"value": t_touch, "target": 6.0, "ok": t_touch <= 6.0}
    if "paper" in res["separate"]:
        ratio = g("separate", "paper", "ring_rms_px") / g("separate", sp, "ring_rms_px")
        out["ring_accuracy_vs_paper"] = {"value": ratio, "target": 20.0, "ok": ratio >= 20.0}
    if "ncc_rot" in res["separate"]:
        speed = g("separate", "ncc_rot", "median_ms") / t_sep
        out["speed_vs_ncc_rot"] = {"value": speed, "target": 30.0, "ok": speed >= 30.0}
        for case in CASES:
            mine, theirs = _both(res[case][sp]), _both(res[case]["ncc_rot"])
            out[f"{case}_rms_vs_ncc_rot"] = {"value": mine / theirs, "target": 1.0,
                                             "ok": mine <= theirs}
    return out


@cli_main("vision.py")
def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print a Markdown table; write JSON if asked."""
    import cv2

    args = parse_args("Vision benchmark: all detectors, time and accuracy.", argv,
                      default_json=DEFAULT_JSON)
    cv2.setNumThreads(1)
    spec = MarkSpec.paper()
    n = 3 if args.fast else 50
    slow_n = 1 if args.fast else n  # ncc_rot and pc take 0.3-0.7 s per frame
    # warm up caches and compiled kernels before anything is timed
    for case in CASES[:1] if args.fast else CASES:
        for img, _ in make_frames(case, 1, spec, 999):
            for m in METHODS:
                detect_marks(img, spec, method=m)
            for _ in range(5):
                detect_marks(img, spec)
    results: dict[str, dict[str, dict[str, Any]]] = {}
    rows = []
    for k, case in enumerate(CASES):
        frames = make_frames(case, n, spec, seed=100 + k)
        results[case] = {}
        for method in METHODS:
            use = frames[:slow_n] if method in ("ncc_rot", "pc") else frames
            r = evaluate(method, use, spec)
            results[case][method] = r
            rows.append({"case": case, **r})
    checks = _checks(results)
    cols = ["case", "method", "frames", "ring_found", "cross_found", "median_ms",
            "ring_rms_px", "ring_max_px", "cross_rms_px", "cross_max_px", "angle_rms_deg"]
    print(markdown_table([{c: ("-" if r[c] is None else r[c]) for c in cols} for r in rows],
                         cols))
    print()
    print(markdown_table([{"target": k, "value": v["value"], "limit": v["target"],
                           "ok": v["ok"]} for k, v in checks.items()],
                         ["target", "value", "limit", "ok"]))
    payload = {"benchmark": "vision", "fast": args.fast, "frames_per_case": n,
               "slow_method_frames": slow_n, "results": results, "targets": checks}
    write_json(args.json or (FAST_JSON if args.fast else DEFAULT_JSON), payload)
    return 0


if __name__ == "__main__":
    sys.exit(main())
