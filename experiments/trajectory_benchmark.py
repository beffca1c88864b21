"""Minimum-time trajectories vs ruckig's bound and the quintic baselines.

Also 3- vs 4-axis under force limits. Prints tables, writes results/trajectory_benchmark.json.
"""

import sys

from visalign_opt.bench.trajectory import main

if __name__ == "__main__":
    sys.exit(main())
