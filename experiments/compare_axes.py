"""3-axis vs 4-axis control on the same simulated hardware: a table, JSON and figures."""

import sys

from visalign_opt.commands.compare import main

if __name__ == "__main__":
    sys.exit(main())
