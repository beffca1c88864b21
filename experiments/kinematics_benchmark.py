"""How fast are the 4PPR kinematics? Prints a table, writes results/kinematics_benchmark.json."""

import sys

from visalign_opt.bench.kinematics import main

if __name__ == "__main__":
    sys.exit(main())
