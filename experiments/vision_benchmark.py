"""Every mark detector on the same random frames: time per frame and accuracy vs ground truth.

Prints Markdown tables and writes results/vision_benchmark.json (``--json PATH`` to change;
``--fast`` or VISALIGN_FAST=1 for a smoke run, written to results/vision_benchmark_fast.json).
"""

import sys

from visalign_opt.bench.vision import main

if __name__ == "__main__":
    sys.exit(main())
