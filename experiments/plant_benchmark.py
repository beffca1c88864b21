"""How fast and how accurate is the stage simulator?

Prints tables, writes results/plant_benchmark.json (wall time per simulated second, energy
drift, sub-step refinement error).
"""

import sys

from visalign_opt.bench.plant import main

if __name__ == "__main__":
    sys.exit(main())
