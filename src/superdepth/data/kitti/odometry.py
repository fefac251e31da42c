"""The KITTI odometry layout: sequences with stereo colour images, calibration and ground-truth poses.

Layout (Geiger et al., CVPR 2012), ``root`` being the folder that holds ``sequences`` and ``poses``
(``dataset/`` in the official archives)::

    <root>/sequences/XX/image_2/%06d.png, image_3/%06d.png, calib.txt, times.txt
    <root>/poses/XX.txt      one row-major 3x4 [R | t] per frame, camera 0 to world (sequences 00-10)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from superdepth.data.kitti.calib import OdometryCalibration, read_odometry_calibration
from superdepth.data.kitti.frames import (
    IMAGE_EXTENSIONS,
    README_HINT,
    DirectoryCache,
    StereoFrameDataset,
    read_rgb_image,
)
from superdepth.data.kitti.raw import require_root
from superdepth.data.kitti.splits import SplitEntry, is_decimal, read_split_file
from superdepth.errors import DataError

__all__ = ["GROUND_TRUTH_SEQUENCES", "KittiOdometryDataset", "OdometryLayout", "OdometrySequence", "read_poses"]

GROUND_TRUTH_SEQUENCES = tuple(f"{i:02d}" for i in range(11))


def read_poses(path: str | Path) -> np.ndarray:
    """``(N, 4, 4)`` float64 poses of a KITTI ``poses/XX.txt`` (12 finite numbers per line, blank lines skipped).

    This reads the file alone; ``OdometryLayout.cam0_poses`` also checks that a sequence's file has one pose per
    image.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataError: a line without 12 numbers, a non-finite number (both name the file and line), or no pose.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"poses file not found: {path}")
    poses = []
    for line_number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            values = np.array(line.split(), dtype=np.float64)
        except ValueError as error:
            raise DataError(f"{path}:{line_number}: {error}") from None
        if values.size != 12:
            raise DataError(f"{path}:{line_number}: a pose has 12 numbers (3x4 row-major), got {values.size}")
        if not np.isfinite(values).all():
            raise DataError(f"{path}:{line_number}: a pose must be finite, got {line.strip()!r}")
        pose = np.eye(4)
        pose[:3] = values.reshape(3, 4)
        poses.append(pose)
    if not poses:
        raise DataError(f"poses file {path} is empty")
    return np.stack(poses)


def _frame_images(directory: Path) -> dict[int, str]:
    """``{frame: file name}`` of the images in ``directory`` (``{}`` if it does not exist)."""
    try:
        names = os.listdir(directory)
    except (FileNotFoundError, NotADirectoryError):
        return {}
    return {int(name.split(".")[0]): name for name in names if _is_frame_image(name)}


def _is_frame_image(name: str) -> bool:
    """``name`` is a frame's image: ``<digits>.<image extension>`` (other files beside the images are not frames)."""
    return name.lower().endswith(IMAGE_EXTENSIONS) and is_decimal(name.split(".")[0])


def _sequence_name(sequence: str | int) -> str:
    text = str(sequence)
    if not is_decimal(text):
        raise ValueError(f"an odometry sequence is a number such as '09', got {sequence!r}")
    return f"{int(text):02d}"


class OdometryLayout:
    """File locations of a KITTI odometry root (the folder that holds ``sequences/`` and ``poses/``)."""

    def __init__(self, root: str | Path):
        self.root = require_root(root, "KITTI odometry")
        # Plain dicts rather than functools caches, so that the layout pickles into spawned loader workers.
        self._calibrations: dict[str, OdometryCalibration] = {}
        self._poses: dict[str, np.ndarray] = {}
        self._image_sizes: dict[str, tuple[tuple[int, int], str]] = {}

    def folder_path(self, folder: str) -> Path:
        return self.root / "sequences" / folder

    def image_dir(self, folder: str, camera: int) -> Path:
        return self.root / "sequences" / folder / f"image_{camera}"

    def image_stem(self, frame: int) -> str:
        return f"{frame:06d}"

    def calibration_files(self, folder: str) -> list[Path]:
        return [self.root / "sequences" / folder / "calib.txt"]

    def calibration(self, folder: str) -> OdometryCalibration:
        if folder not in self._calibrations:
            self._calibrations[folder] = read_odometry_calibration(self.root / "sequences" / folder / "calib.txt")
        return self._calibrations[folder]

    def intrinsics(self, folder: str, camera: int) -> np.ndarray:
        return self.calibration(folder).intrinsics(camera)

    def image_size(self, folder: str, camera: int) -> tuple[tuple[int, int], str]:
        """``(width, height)`` the sequence's ``calib.txt`` is taken to hold at, and where it comes from.

        ``calib.txt`` gives no image size (the raw layout's ``S_rect_0c``), so the size of the sequence's first
        left image (its lowest frame; the right camera's if there is no left one) stands for it: the rectified
        pair shares one size, and every other image of either camera must match it. Cached per sequence.
        """
        if folder not in self._image_sizes:
            for directory in (self.image_dir(folder, 2), self.image_dir(folder, 3)):
                images = _frame_images(directory)
                if images:
                    first = directory / images[min(images)]
                    source = f"the sequence's first image {first} (calib.txt gives no image size)"
                    self._image_sizes[folder] = (read_rgb_image(first).size, source)
                    break
            else:
                raise FileNotFoundError(f"odometry sequence {folder} has no images in {self.image_dir(folder, 2)}")
        return self._image_sizes[folder]

    def baseline(self, folder: str) -> float:
        return self.calibration(folder).baseline

    def poses_path(self, folder: str) -> Path:
        return self.root / "poses" / f"{folder}.txt"

    def pose_files(self, folder: str, frame: int) -> list[Path]:
        return [self.poses_path(folder)]

    def has_poses(self, folder: str, cache: DirectoryCache) -> bool:
        return cache.exists(self.poses_path(folder))

    def cam0_poses(self, folder: str) -> np.ndarray:
        """``(N, 4, 4)`` camera-0-to-world poses of a sequence, as in ``poses/XX.txt`` (cached).

        Raises:
            DataError: the file is malformed (:func:`read_poses`), or its pose count differs from the
                sequence's left-image count (frame ``k`` takes line ``k``: a file longer or shorter than the
                images belongs to another sequence or was cut; it would be scored against the wrong frames).
        """
        if folder not in self._poses:
            path = self.poses_path(folder)
            poses = read_poses(path)
            image_dir = self.image_dir(folder, 2)
            num_images = len(_frame_images(image_dir))
            # Without an image folder there is nothing to pair the poses with (the loaders report the folder).
            if image_dir.is_dir() and len(poses) != num_images:
                raise DataError(
                    f"{path}: {len(poses)} poses, but sequence {folder} has {num_images} images in {image_dir}; "
                    "a poses file holds one line per image"
                )
            self._poses[folder] = poses
        return self._poses[folder]

    def camera_to_world(self, folder: str, camera: int, frame: int) -> np.ndarray:
        poses = self.cam0_poses(folder)
        if not 0 <= frame < len(poses):
            raise IndexError(f"{self.poses_path(folder)} has {len(poses)} poses, frame {frame} requested")
        return poses[frame] @ self.calibration(folder).camera_to_cam0(camera)

    def gt_files(self, folder: str, camera: int, frame: int, source: str) -> list[Path]:
        raise ValueError("the KITTI odometry layout has no ground-truth depth; use gt=None")

    def gt_depth(self, folder: str, camera: int, frame: int, source: str, vel_depth: bool = True) -> np.ndarray:
        raise ValueError("the KITTI odometry layout has no ground-truth depth; use gt=None")


class OdometrySequence:
    """One odometry sequence: frame count, calibration and ground-truth trajectory for evaluation.

    Args:
        root: the odometry root (holds ``sequences/`` and ``poses/``).
        sequence: e.g. ``"09"`` or ``9``.
    """

    def __init__(self, root: str | Path, sequence: str | int):
        self.layout = OdometryLayout(root)
        self.name = _sequence_name(sequence)
        if not self.layout.folder_path(self.name).is_dir():
            raise FileNotFoundError(f"odometry sequence folder not found: {self.layout.folder_path(self.name)}")
        self._cache = DirectoryCache()

    @property
    def frames(self) -> list[int]:
        """Frame indices of the left colour images, ascending."""
        directory = self.layout.image_dir(self.name, 2)
        return sorted(int(n.split(".")[0]) for n in self._cache.names(directory) if _is_frame_image(n))

    @property
    def calibration(self) -> OdometryCalibration:
        return self.layout.calibration(self.name)

    @property
    def has_poses(self) -> bool:
        return self.layout.has_poses(self.name, self._cache)

    def camera_poses(self, camera: int = 2) -> np.ndarray:
        """``(N, 4, 4)`` camera-``camera``-to-world ground-truth poses (the official file is camera 0's)."""
        return self.layout.cam0_poses(self.name) @ self.calibration.camera_to_cam0(camera)

    def times(self) -> np.ndarray:
        """``(N,)`` timestamps in seconds from ``times.txt``."""
        path = self.layout.folder_path(self.name) / "times.txt"
        if not path.is_file():
            raise FileNotFoundError(f"times file not found: {path}")
        return np.loadtxt(path, dtype=np.float64, ndmin=1)


def sequence_entries(layout: OdometryLayout, sequences: Sequence[str | int]) -> list[SplitEntry]:
    """Every left-camera frame of ``sequences`` as split entries (``line_number`` = position in the sequence)."""
    cache = DirectoryCache()
    entries = []
    for sequence in sequences:
        name = _sequence_name(sequence)
        directory = layout.image_dir(name, 2)
        if not directory.is_dir():
            raise FileNotFoundError(f"odometry sequence images not found: {directory}. {README_HINT}")
        frames = sorted(int(n.split(".")[0]) for n in cache.names(directory) if _is_frame_image(n))
        entries += [SplitEntry(name, frame, "l", i + 1, directory) for i, frame in enumerate(frames)]
    if not entries:
        raise ValueError(f"no frames found in odometry sequences {list(sequences)} under {layout.root}")
    return entries


class KittiOdometryDataset(StereoFrameDataset):
    """KITTI odometry frames as stereo samples with temporal context and ground-truth poses.

    Give either ``sequences`` (every frame of each) or ``split_file`` (odometry format ``<seq> <frame> <l|r>``).
    ``pose`` / ``context_pose`` are present where ``poses/XX.txt`` exists for every sequence used (00-10).

    Args:
        root: the odometry root.
        sequences: e.g. ``["00", ..., "08"]``.
        split_file: alternative to ``sequences``.
        height, width: training resolution, pixels.
        **kwargs: as :class:`~superdepth.data.kitti.frames.StereoFrameDataset` (no ``gt``).
    """

    def __init__(
        self,
        root: str | Path,
        *,
        height: int,
        width: int,
        sequences: Sequence[str | int] | None = None,
        split_file: str | Path | None = None,
        context_offsets: Sequence[int] = (),
        **kwargs,
    ):
        if (sequences is None) == (split_file is None):
            raise ValueError("give exactly one of sequences and split_file")
        if kwargs.get("gt") is not None:
            raise ValueError("the KITTI odometry layout has no ground-truth depth; use gt=None")
        layout = OdometryLayout(root)
        if split_file is not None:
            entries = read_split_file(split_file, layout="odometry")
        else:
            entries = sequence_entries(layout, sequences)
        super().__init__(layout, entries, height=height, width=width, context_offsets=context_offsets, **kwargs)
