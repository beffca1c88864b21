"""Allocation-QP backends, controller step time and closed-loop internal force.

Thin wrapper around ``visalign bench qp``; writes ``results/qp_benchmark.json`` by default.
Set VISALIGN_FAST=1 (or pass ``--fast``) for a smoke run of a few seconds.
"""

from __future__ import annotations

import sys

from visalign_opt.bench import qp

DEFAULT_JSON = "results/qp_benchmark.json"

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--json" not in argv:
        argv += ["--json", DEFAULT_JSON]
    raise SystemExit(qp.main(argv))
