"""The paper's Table 2, trajectory errors of the pose stage: ``make odometry-table``
(see superdepth.experiments.odometry_table)."""

import sys

from superdepth.experiments.odometry_table import main

if __name__ == "__main__":
    sys.exit(main())
