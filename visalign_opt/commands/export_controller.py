"""``visalign export-controller FOLDER``: a recipe's controller step as a C99 folder.

The controller of a recipe (``--controller``: the four-drive QP ``qp4``, ``qp3`` with X
failed, the four joint PIDs ``pid4`` or the paper's three ``pid3``) for the default
simulated machine, commissioned (the default) or with the drawing's stage model
(``--uncommissioned``), is written by :func:`~visalign_opt.export.export_controller`, with
test vectors recorded from a second, identical controller aligning the simulated paper world.
``--check`` builds the folder with the system compiler and replays the vectors through the C
step (exit 1 on any difference).
"""

from __future__ import annotations

import argparse
import json
import subprocess
from dataclasses import replace


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the export arguments."""
    parser.add_argument("folder", help="the folder to write (created; files overwritten)")
    parser.add_argument("--controller", choices=("qp4", "qp3", "pid4", "pid3"), default="qp4",
                        help="the recipe whose controller is exported (default qp4)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--commissioned", action="store_true",
                       help="the stage model a commissioning measured on the simulated "
                            "machine (the default)")
    group.add_argument("--uncommissioned", action="store_true",
                       help="the drawing's stage model instead of the commissioned one")
    parser.add_argument("--check", action="store_true",
                        help="build with the system compiler and replay the test vectors")


def run(args: argparse.Namespace) -> int:
    """Export, record the vectors, optionally build and replay; 1 when the replay differs."""
    from ..export import VectorRecorder, build, export_controller
    from ..export.build import HARNESS
    from ..export.writer import render
    from ..scenarios import STANDARD_SCENARIOS, align_setup, build_setup

    scenario = replace(STANDARD_SCENARIOS[0], commissioned=not args.uncommissioned)
    controller = build_setup(scenario, args.controller).controller
    files = render(controller)  # refuses what the C step does not cover, before the recording
    setup = build_setup(scenario, args.controller)  # its twin records the vectors
    assert render(setup.controller) == files
    recorder = VectorRecorder(setup.controller)
    result = align_setup(replace(setup, controller=recorder))
    recorder.vectors.comments.append(f"{scenario.name} world, {args.controller}, "
                                     f"{'commissioned' if scenario.commissioned else 'drawing'}"
                                     f" stage model: {result.reason}")
    folder = export_controller(controller, args.folder, vectors=recorder.vectors,
                               title=f"recipe {args.controller}, {recorder.vectors.comments[-1]}")
    print(f"wrote {folder}: {', '.join(sorted(p.name for p in folder.iterdir()))} "
          f"({recorder.vectors.steps} recorded steps)")
    if not args.check:
        return 0
    build(folder)
    proc = subprocess.run([f"./{HARNESS}", "vectors.txt"], cwd=folder, capture_output=True,
                          text=True, check=False)
    report = json.loads(proc.stdout)
    print(f"replayed {report['steps']} steps through the C step: {report['mismatches']} "
          f"mismatches, max force difference {report['max_abs_error']:.1e} N")
    return 0 if proc.returncode == 0 else 1
