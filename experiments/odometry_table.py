"""The paper's Table 2, trajectory errors of the pose stage: ``make odometry-table``
(see superdepth.tables.odometry_table)."""

import sys

from superdepth.tables.odometry_table import main

if __name__ == "__main__":
    sys.exit(main())
