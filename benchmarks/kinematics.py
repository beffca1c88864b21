"""Kinematics benchmark: per-call cost of inverse + jacobian, FK, and the vectorised forms.

Run ``python benchmarks/kinematics.py [--json PATH] [--fast]`` or, from a source checkout,
``visalign bench kinematics``; writes ``results/kinematics_benchmark.json`` by default.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.pose import Pose2D
from visalign_opt.reporting import markdown_table, summary_us, time_calls, write_json
from visalign_opt.stage import paper_stage

DEFAULT_JSON = "results/kinematics_benchmark.json"


def run(fast: bool = False) -> dict:
    """Time the kinematics; return a results dict (rows + figures of merit)."""
    stage = paper_stage()
    general = stage.perturbed(axis_offsets=[50e-6, 0, 0, 0])  # general geometry: Gauss-Newton FK
    pose = Pose2D(7.5e-4, 2.5e-5, -8.2e-3)
    q = stage.inverse(pose)
    n_calls = 2_000 if fast else 50_000
    n_many = 10_000 if fast else 100_000
    rng = np.random.default_rng(1)
    poses = rng.uniform([-1e-3, -1e-3, -0.017], [1e-3, 1e-3, 0.017], (n_many, 3))

    cases = {
        "inverse + jacobian (one Pose2D)": lambda: (stage.inverse(pose), stage.jacobian(pose)),
        "inverse (one Pose2D)": lambda: stage.inverse(pose),
        "jacobian (one Pose2D)": lambda: stage.jacobian(pose),
        "forward, closed form": lambda: stage.forward(q),
        "forward, Gauss-Newton (general)": lambda: general.forward(q),
        "internal_mode": lambda: stage.internal_mode(pose),
    }
    rows: list[dict[str, Any]] = []
    for name, fn in cases.items():
        reps = n_calls if "Gauss" not in name else n_calls // 10
        rows.append({"case": name, **summary_us(time_calls(fn, reps))})
    many = {
        f"inverse, {n_many} poses": lambda: stage.inverse(poses),
        f"jacobian, {n_many} poses": lambda: stage.jacobian(poses),
    }
    for name, fn in many.items():
        s = summary_us(time_calls(fn, 5 if fast else 20, warmup=1))
        rows.append({"case": name, **s, "per_pose_ns": s["median_us"] * 1e3 / n_many})
    ik_jac = rows[0]["median_us"]
    return {"rows": rows, "inverse_plus_jacobian_median_us": ik_jac,
            "target_us": 10.0, "meets_target": ik_jac <= 10.0, "fast": fast}


@cli_main("kinematics.py")
def main(argv: Sequence[str] | None = None) -> int:
    """Print the Markdown table and write JSON (default ``results/kinematics_benchmark.json``)."""
    args = parse_args(__doc__ or "", argv, default_json=DEFAULT_JSON)
    results = run(args.fast)
    print(markdown_table(results["rows"], ["case", "median_us", "p99_us", "per_pose_ns", "n"],
                         ["case", "median [µs]", "p99 [µs]", "per pose [ns]", "calls"]))
    print(f"\ninverse + jacobian median {results['inverse_plus_jacobian_median_us']:.2f} µs "
          f"(target ≤ {results['target_us']:.0f} µs)")
    write_json(args.json or DEFAULT_JSON, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
