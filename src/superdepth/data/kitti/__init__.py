"""KITTI raw and odometry layouts: calibration, split files, datasets, velodyne ground truth."""

from __future__ import annotations

from superdepth.data.kitti.calib import (
    CalibrationError,
    OdometryCalibration,
    RawCalibration,
    read_calib_file,
    read_odometry_calibration,
    read_raw_calibration,
)
from superdepth.data.kitti.export_gt import export_gt_depths, read_gt_npz
from superdepth.data.kitti.frames import StereoFrameDataset, read_rgb_image
from superdepth.data.kitti.odometry import KittiOdometryDataset, OdometrySequence, read_poses
from superdepth.data.kitti.raw import KittiRawDataset, RawLayout
from superdepth.data.kitti.splits import MissingFilesError, SplitEntry, read_split_file
from superdepth.data.kitti.velodyne import read_depth_png, read_velodyne_points, velodyne_to_depth

__all__ = [
    "CalibrationError",
    "KittiOdometryDataset",
    "KittiRawDataset",
    "MissingFilesError",
    "OdometryCalibration",
    "OdometrySequence",
    "RawCalibration",
    "RawLayout",
    "SplitEntry",
    "StereoFrameDataset",
    "export_gt_depths",
    "read_calib_file",
    "read_depth_png",
    "read_gt_npz",
    "read_odometry_calibration",
    "read_poses",
    "read_raw_calibration",
    "read_rgb_image",
    "read_split_file",
    "read_velodyne_points",
    "velodyne_to_depth",
]
