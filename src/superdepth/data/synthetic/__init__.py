"""A procedural driving world rendered into the KITTI raw and odometry layouts, with exact dense
depth, lidar scans and poses: the default dataset of superdepth (see docs/synthetic_world.md).

`ensure_world(root, ...)` renders it (or reuses / completes it); `superdepth-synth` is its CLI.
"""

from __future__ import annotations

from .world import DATE, SPLIT_NAME, WorldError, WorldSpec, drive_name, ensure_world, read_world_info

__all__ = ["DATE", "SPLIT_NAME", "WorldError", "WorldSpec", "drive_name", "ensure_world", "read_world_info"]
