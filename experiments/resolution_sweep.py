"""The paper's Fig. 3, metrics against input resolution: ``make resolution-sweep``
(see superdepth.tables.resolution_sweep)."""

import sys

from superdepth.tables.resolution_sweep import main

if __name__ == "__main__":
    sys.exit(main())
