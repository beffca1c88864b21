"""Stability margin of the task loop: prints a table, writes results/loop_margin_benchmark.json."""

import sys

from visalign_opt.bench.loop_margin import main

if __name__ == "__main__":
    sys.exit(main())
