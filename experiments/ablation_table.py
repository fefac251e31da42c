"""The paper's Table 1 ablation: ``make ablation-table`` (see superdepth.tables.ablation)."""

import sys

from superdepth.tables.ablation import main

if __name__ == "__main__":
    sys.exit(main())
