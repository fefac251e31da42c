"""Pure tensor geometry, no learned state: camera model, SE(3) / log-quaternion poses, differentiable warps."""

from __future__ import annotations

from superdepth.geometry.camera import (
    backproject,
    crop_intrinsics,
    depth_to_disparity,
    disparity_to_depth,
    pixel_grid,
    project,
    scale_intrinsics,
)
from superdepth.geometry.pose import (
    chain_relative_poses,
    compose_poses,
    invert_pose,
    log_quaternion_to_matrix,
    log_quaternion_to_quaternion,
    matrix_to_log_quaternion,
    pose_vec_to_matrix,
    quaternion_to_log_quaternion,
    relative_poses,
)
from superdepth.geometry.warp import stereo_warp, view_warp

__all__ = [
    "backproject",
    "chain_relative_poses",
    "compose_poses",
    "crop_intrinsics",
    "depth_to_disparity",
    "disparity_to_depth",
    "invert_pose",
    "log_quaternion_to_matrix",
    "log_quaternion_to_quaternion",
    "matrix_to_log_quaternion",
    "pixel_grid",
    "pose_vec_to_matrix",
    "project",
    "quaternion_to_log_quaternion",
    "relative_poses",
    "scale_intrinsics",
    "stereo_warp",
    "view_warp",
]
