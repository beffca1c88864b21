"""``visalign align``: one look-and-move alignment on the simulated stage, from the flags."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the align arguments (misalignment in µm and µrad)."""
    from .._cli_errors import (
        finite_float,
        int_in,
        nonnegative_float,
        output_file,
        positive_float,
        seed_int,
    )
    from ..scenarios import CONTROLLERS, Scenario

    d = Scenario()
    parser.add_argument("--dx-um", type=finite_float, default=d.dx * 1e6,
                        help="initial Δx [µm]")
    parser.add_argument("--dy-um", type=finite_float, default=d.dy * 1e6,
                        help="initial Δy [µm]")
    parser.add_argument("--dphi-urad", type=finite_float, default=d.dphi * 1e6,
                        help="initial Δφ [µrad]")
    parser.add_argument("--controller", choices=sorted(CONTROLLERS), default="qp4")
    parser.add_argument("--backend", choices=("python", "c"), default="python",
                        help="run the controller's step in Python (default) or compiled to C "
                             "(visalign_opt.export; needs a C compiler)")
    parser.add_argument("--base-offset-um", type=finite_float, default=0.0,
                        help="true base-point error of limb U along its axis [µm]")
    parser.add_argument("--friction-scale", type=positive_float, default=1.0,
                        help="true friction relative to nominal")
    parser.add_argument("--backlash-um", type=nonnegative_float, default=0.0,
                        help="true backlash [µm]")
    parser.add_argument("--preload", type=finite_float, default=0.0,
                        help="internal-force preload the QP controller holds [N] (takes up "
                             "backlash; the standard backlash scenario uses 30)")
    parser.add_argument("--max-cycles", type=int_in(1, 1000), default=5,
                        help="most look-and-move cycles, 1..1000 (default 5)")
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the camera noise")
    parser.add_argument("--json", metavar="PATH", type=output_file,
                        help="write the metrics as JSON")
    parser.add_argument("--record", metavar="FOLDER",
                        help="write the run (frames, detections, commands, encoder traces) to "
                             "this new folder; visalign replay FOLDER re-runs its vision")


def run(args: argparse.Namespace) -> int:
    """Align and print the per-cycle report; exit 0 only when aligned."""
    from .._validate import write_text
    from ..export.recipes import with_backend
    from ..scenarios import Scenario, run_scenario

    scenario = Scenario("cli", dx=args.dx_um * 1e-6, dy=args.dy_um * 1e-6,
                        dphi=args.dphi_urad * 1e-6, base_offset_u=args.base_offset_um * 1e-6,
                        friction_scale=args.friction_scale, backlash=args.backlash_um * 1e-6,
                        qp_preload=args.preload, seed=args.seed)
    chosen = with_backend([args.controller], args.backend)[0]
    result, metrics = run_scenario(scenario, chosen, max_cycles=args.max_cycles,
                                   record=args.record)
    print(result.report())
    if args.json:
        write_text(Path(args.json), json.dumps({"scenario": scenario.to_dict(),
                                                "controller": args.controller,
                                                "backend": args.backend,
                                                "metrics": metrics}, indent=2) + "\n",
                   "--json")
    return 0 if result.success else 1
