"""Evaluation metrics: KITTI Eigen-protocol depth errors and visual-odometry errors."""

from __future__ import annotations

from superdepth.metrics.depth import (
    CROP_NAMES,
    DEPTH_ERROR_NAMES,
    DepthMetrics,
    compute_depth_errors,
    crop_mask,
    disparity_to_depth_at_gt_resolution,
    eigen_crop_mask,
    garg_crop_mask,
)
from superdepth.metrics.odometry import (
    ALIGNMENTS,
    KITTI_SEGMENT_LENGTHS,
    absolute_trajectory_error,
    kitti_odometry_errors,
    relative_to_first,
    snippet_ate,
    trajectory_snippet_ate,
    trajectory_snippets,
    umeyama_alignment,
)

__all__ = [
    "ALIGNMENTS",
    "CROP_NAMES",
    "DEPTH_ERROR_NAMES",
    "KITTI_SEGMENT_LENGTHS",
    "DepthMetrics",
    "absolute_trajectory_error",
    "compute_depth_errors",
    "crop_mask",
    "disparity_to_depth_at_gt_resolution",
    "eigen_crop_mask",
    "garg_crop_mask",
    "kitti_odometry_errors",
    "relative_to_first",
    "snippet_ate",
    "trajectory_snippet_ate",
    "trajectory_snippets",
    "umeyama_alignment",
]
