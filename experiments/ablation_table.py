"""The paper's Table 1 ablation: ``make ablation-table`` (see superdepth.experiments.ablation)."""

import sys

from superdepth.experiments.ablation import main

if __name__ == "__main__":
    sys.exit(main())
