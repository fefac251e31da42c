"""Pose probe: pose-only training of PoseNet on fixed depth (the world's ground truth or a stereo checkpoint's),
scored against the true motion of long synthetic drives (see superdepth.tables.pose_probe).

    python experiments/pose_probe.py --world WORLD --train 10,11,12 --test 13 --output results/pose_probe.json
"""

import sys

from superdepth.tables.pose_probe import main

if __name__ == "__main__":
    sys.exit(main())
