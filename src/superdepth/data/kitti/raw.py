"""The KITTI raw layout and its dataset: stereo pairs, temporal context, velodyne / dense ground truth.

Layout (KITTI raw devkit, Geiger et al., IJRR 2013)::

    <root>/<date>/calib_cam_to_cam.txt, calib_velo_to_cam.txt, calib_imu_to_velo.txt
    <root>/<date>/<date>_drive_NNNN_sync/image_02/data/%010d.png (or .jpg)   left colour
                                         image_03/data/%010d.png (or .jpg)   right colour
                                         velodyne_points/data/%010d.bin
                                         oxts/data/%010d.txt                 (optional: ground-truth poses)
                                         proj_depth/groundtruth/image_02/%010d.png (optional: dense GT)

Depth-benchmark PNGs are also found where the KITTI depth benchmark puts them, under
``<dense_gt_root>/{train,val}/<drive>/proj_depth/groundtruth/image_0c/``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from superdepth.data.kitti.calib import RawCalibration, calib_matrix, read_calib_file, read_raw_calibration
from superdepth.data.kitti.frames import README_HINT, DirectoryCache, StereoFrameDataset
from superdepth.data.kitti.splits import read_split_file
from superdepth.data.kitti.velodyne import read_depth_png, read_velodyne_points, velodyne_to_depth
from superdepth.errors import DataError

__all__ = ["KittiRawDataset", "RawLayout", "oxts_to_pose", "require_root"]

EARTH_RADIUS = 6378137.0  # metres, WGS84, as in the KITTI devkit


def require_root(root: str | Path, what: str) -> Path:
    """``root`` as a Path, or a ``FileNotFoundError`` naming it and pointing to docs/kitti.md."""
    root = Path(root).expanduser()
    if not root.is_dir():
        raise FileNotFoundError(f"{what} root not found: {root}. {README_HINT}")
    return root


def oxts_to_pose(packet: np.ndarray, mercator_scale: float) -> np.ndarray:
    """``(4, 4)`` IMU-to-world pose of one OXTS packet (lat, lon, alt, roll, pitch, yaw, ...), KITTI devkit.

    ``mercator_scale = cos(lat_0)`` of a reference latitude, so that x / y are metres near it.
    """
    lat, lon, alt, roll, pitch, yaw = packet[:6]
    tx = mercator_scale * lon * np.pi * EARTH_RADIUS / 180.0
    ty = mercator_scale * EARTH_RADIUS * np.log(np.tan((90.0 + lat) * np.pi / 360.0))
    cx, sx, cy, sy, cz, sz = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    pose = np.eye(4)
    pose[:3, :3] = Rz @ Ry @ Rx
    pose[:3, 3] = (tx, ty, alt)
    return pose


def _read_oxts(path: Path) -> np.ndarray:
    try:
        values = np.array(path.read_text().split(), dtype=np.float64)
    except ValueError as error:
        raise DataError(f"{path}: an OXTS packet is a line of numbers: {error}") from None
    if values.size < 6:
        raise DataError(
            f"{path}: an OXTS packet has at least 6 numbers (lat lon alt roll pitch yaw), got {values.size}"
        )
    if not np.isfinite(values[:6]).all():
        raise DataError(f"{path}: lat lon alt roll pitch yaw must be finite, got {values[:6].tolist()}")
    return values


class RawLayout:
    """File locations of a KITTI raw root (the folder that holds the ``<date>`` folders)."""

    def __init__(self, root: str | Path, dense_gt_root: str | Path | None = None):
        self.root = require_root(root, "KITTI raw")
        self.dense_gt_root = Path(dense_gt_root).expanduser() if dense_gt_root is not None else None
        # Plain dicts rather than functools caches, so that the layout pickles into spawned loader workers.
        self._calibrations: dict[str, RawCalibration] = {}
        self._imu_to_cameras: dict[tuple[str, int], np.ndarray] = {}
        self._oxts_origins: dict[str, tuple[float, np.ndarray]] = {}  # folder -> (Mercator scale, origin)

    def folder_path(self, folder: str) -> Path:
        return self.root / folder

    def image_dir(self, folder: str, camera: int) -> Path:
        return self.root / folder / f"image_0{camera}" / "data"

    def image_stem(self, frame: int) -> str:
        return f"{frame:010d}"

    def calibration_files(self, folder: str) -> list[Path]:
        date = self.root / folder.split("/")[0]
        return [date / "calib_cam_to_cam.txt", date / "calib_velo_to_cam.txt"]

    def calibration(self, folder: str) -> RawCalibration:
        """Calibration of the date a drive folder belongs to (cached)."""
        date = folder.split("/")[0]
        if date not in self._calibrations:
            self._calibrations[date] = read_raw_calibration(self.root / date)
        return self._calibrations[date]

    def intrinsics(self, folder: str, camera: int) -> np.ndarray:
        return self.calibration(folder).intrinsics(camera)

    def image_size(self, folder: str, camera: int) -> tuple[tuple[int, int], str]:
        """``(width, height)`` of ``camera``'s rectified images from ``S_rect_0c`` of the date's calibration."""
        return self.calibration(folder).image_size[camera], f"S_rect_0{camera} of {self.calibration_files(folder)[0]}"

    def baseline(self, folder: str) -> float:
        return self.calibration(folder).baseline

    # Poses from the OXTS (GPS / IMU) packets, as in the KITTI raw devkit.
    def _oxts_path(self, folder: str, frame: int) -> Path:
        return self.root / folder / "oxts" / "data" / f"{frame:010d}.txt"

    def pose_files(self, folder: str, frame: int) -> list[Path]:
        date = self.root / folder.split("/")[0]
        return [self._oxts_path(folder, frame), date / "calib_imu_to_velo.txt"]

    def has_poses(self, folder: str, cache: DirectoryCache) -> bool:
        date = self.root / folder.split("/")[0]
        return bool(cache.names(self.root / folder / "oxts" / "data")) and cache.exists(date / "calib_imu_to_velo.txt")

    def _imu_to_camera(self, date: str, camera: int) -> np.ndarray:
        if (date, camera) not in self._imu_to_cameras:
            self._imu_to_cameras[date, camera] = self._read_imu_to_camera(date, camera)
        return self._imu_to_cameras[date, camera]

    def _read_imu_to_camera(self, date: str, camera: int) -> np.ndarray:
        path = self.root / date / "calib_imu_to_velo.txt"
        entries = read_calib_file(path)
        imu_to_velo = np.eye(4)
        imu_to_velo[:3, :3] = calib_matrix(entries, "R", (3, 3), path)
        imu_to_velo[:3, 3] = calib_matrix(entries, "T", (3, 1), path)[:, 0]
        calib = self.calibration(date)
        R_rect = np.eye(4)
        R_rect[:3, :3] = calib.R_rect_00
        # Rectified camera c = offset of camera c (K^-1 P_rect_0c[:, 3]) after rectified camera 0.
        offset = np.eye(4)
        offset[:3, 3] = np.linalg.solve(calib.P_rect[camera][:, :3], calib.P_rect[camera][:, 3])
        return offset @ R_rect @ calib.velo_to_cam @ imu_to_velo

    def _oxts_origin(self, folder: str) -> tuple[float, np.ndarray]:
        """The drive's Mercator scale and world origin, both from its first packet (as the devkit and pykitti)."""
        if folder not in self._oxts_origins:
            data = self.root / folder / "oxts" / "data"
            first = _read_oxts(min(p for p in data.iterdir() if p.suffix == ".txt"))
            # cos(latitude) of the first packet scales every pose of the drive.
            scale = float(np.cos(first[0] * np.pi / 180.0))
            self._oxts_origins[folder] = scale, oxts_to_pose(first, scale)[:3, 3]
        return self._oxts_origins[folder]

    def camera_to_world(self, folder: str, camera: int, frame: int) -> np.ndarray:
        """``(4, 4)`` camera-``camera``-to-world pose at ``frame`` from the OXTS packet, metres.

        World: the Mercator frame (x east, y north, z up) with its origin at the drive's first IMU position, as
        pykitti's ``T_w_imu``. Absolute Mercator coordinates are millions of metres, which float32 (the batch's
        ``pose``) would round to 0.5 m.
        """
        scale, origin = self._oxts_origin(folder)
        imu_to_world = oxts_to_pose(_read_oxts(self._oxts_path(folder, frame)), scale)
        imu_to_world[:3, 3] -= origin
        return imu_to_world @ np.linalg.inv(self._imu_to_camera(folder.split("/")[0], camera))

    # Ground-truth depth.
    def _velodyne_path(self, folder: str, frame: int) -> Path:
        return self.root / folder / "velodyne_points" / "data" / f"{frame:010d}.bin"

    def _dense_png_path(self, folder: str, camera: int, frame: int) -> Path:
        relative = Path("proj_depth") / "groundtruth" / f"image_0{camera}" / f"{frame:010d}.png"
        candidates = [self.root / folder / relative]
        if self.dense_gt_root is not None:
            drive = folder.split("/")[-1]
            candidates = [self.dense_gt_root / part / drive / relative for part in ("train", "val", "")] + candidates
        for candidate in candidates:
            if candidate.is_file():
                return candidate
        return candidates[-1]

    def gt_files(self, folder: str, camera: int, frame: int, source: str) -> list[Path]:
        if source == "velodyne":
            return [self._velodyne_path(folder, frame)]
        return [self._dense_png_path(folder, camera, frame)]

    def gt_depth(self, folder: str, camera: int, frame: int, source: str, vel_depth: bool = True) -> np.ndarray:
        """``(H, W)`` float32 ground-truth depth at the raw resolution, metres, 0 = none."""
        if source == "velodyne":
            points = read_velodyne_points(self._velodyne_path(folder, frame))
            return velodyne_to_depth(self.calibration(folder), points, camera=camera, vel_depth=vel_depth)
        if source == "dense_png":
            return read_depth_png(self._dense_png_path(folder, camera, frame))
        raise ValueError(f"source must be 'velodyne' or 'dense_png', got {source!r}")


class KittiRawDataset(StereoFrameDataset):
    """A KITTI raw split as stereo samples (keys: see ``superdepth.data.datamodule``).

    Args:
        root: the raw root holding the ``<date>`` folders.
        split_file: a split in the common ``<date>/<drive>_sync <frame> <l|r>`` format.
        height, width: training resolution, pixels.
        dense_gt_root: optional KITTI depth-benchmark root for ``gt="dense_png"``.
        **kwargs: ``context_offsets``, ``context_stereo``, ``edge_policy``, ``gt``, ``poses``,
            ``flip_probability``, ``flip_mode``, ``validate``, ``view_cache_mb`` of
            :class:`~superdepth.data.kitti.frames.StereoFrameDataset`.
    """

    def __init__(
        self,
        root: str | Path,
        split_file: str | Path,
        *,
        height: int,
        width: int,
        dense_gt_root: str | Path | None = None,
        context_offsets: Sequence[int] = (),
        **kwargs,
    ):
        layout = RawLayout(root, dense_gt_root=dense_gt_root)
        super().__init__(
            layout,
            read_split_file(split_file, layout="raw"),
            height=height,
            width=width,
            context_offsets=context_offsets,
            **kwargs,
        )
