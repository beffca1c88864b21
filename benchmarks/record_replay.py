"""Recorded paper-world runs: what a record costs, and whether replay reproduces it.

For each seed the paper's world (``visalign_opt.worlds.paper_world``) is aligned by the 4-axis
QP on the simulated stage with ``align(..., record=FOLDER)``; then ``replay_run(FOLDER)``
detects and measures again on the recorded frames (must: detections identical, misalignments
within 1e-12), and the recorded frames drive ``align`` again through a
:class:`~visalign_opt.vision.SourceRig` on a fresh copy of the same stage (the same
measurements look by look: the rig path is the simulator's). Per seed: looks, record size,
write and replay time, largest detection and misalignment differences.

Run ``python benchmarks/record_replay.py [--json PATH] [--fast]``; writes
``results/record_replay_benchmark.json`` (``--fast``: 3 seeds, ``..._fast.json``).
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from _common import cli_main, parse_args

from visalign_opt.loop import replay_run
from visalign_opt.reporting import markdown_table, write_json
from visalign_opt.scenarios import align_setup, build_setup
from visalign_opt.vision import SourceRig
from visalign_opt.worlds import paper_world

DEFAULT_JSON = "results/record_replay_benchmark.json"
FAST_JSON = "results/record_replay_benchmark_fast.json"


def one_seed(seed: int, folder: Path) -> dict:
    """Record, replay and re-run one seed's paper-world alignment."""
    world = paper_world(seed)
    setup = build_setup(world, "qp4")
    t0 = time.perf_counter()
    result = align_setup(setup, keep_images=True, record=folder)
    recorded_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = replay_run(folder)
    replay_s = time.perf_counter() - t0
    again_setup = build_setup(world, "qp4")
    rig = SourceRig(again_setup.scene.cameras, again_setup.scene.specs,
                    [folder / "frames" / f"camera-{k + 1}" for k in range(2)])
    again = align_setup(replace(again_setup, scene=rig))
    pairs = zip([*result.cycles, result.final_look], [*again.cycles, again.final_look],
                strict=True)
    rig_same = all(a is not None and b is not None and a.measured == b.measured
                   for a, b in pairs)
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    return {"seed": seed, "aligned": result.success, "looks": len(report.looks),
            "size_MB": size / 1e6, "align_record_s": recorded_s, "replay_s": replay_s,
            "detections_identical": report.detections_reproduced,
            "max_centre_diff_px": max(look.centre_diff_px for look in report.looks),
            "max_misalignment_diff": report.max_misalignment_diff,
            "reproduced": report.reproduced, "source_rig_same": rig_same}


@cli_main("record_replay.py")
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args("Record, replay and re-run paper-world alignments.", argv,
                      default_json=DEFAULT_JSON)
    seeds = range(3 if args.fast else 20)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [one_seed(seed, Path(tmp) / f"seed-{seed}") for seed in seeds]
    print(markdown_table(rows, ["seed", "aligned", "looks", "size_MB", "align_record_s",
                                "replay_s", "detections_identical", "max_centre_diff_px",
                                "max_misalignment_diff", "source_rig_same"],
                         ["seed", "aligned", "looks", "record [MB]", "align+record [s]",
                          "replay [s]", "detections identical", "max Δ centre [px]",
                          "max Δ misalignment [m|rad]", "SourceRig run same"]))
    n_ok = sum(r["reproduced"] and r["source_rig_same"] for r in rows)
    print(f"\n{n_ok} of {len(rows)} runs reproduced by replay and by the SourceRig re-run")
    write_json(args.json or (FAST_JSON if args.fast else DEFAULT_JSON),
               {"rows": rows, "fast": args.fast, "reproduced": n_ok, "runs": len(rows)})
    return 0 if n_ok == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
