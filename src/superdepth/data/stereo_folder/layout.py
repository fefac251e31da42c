"""The ``stereo_folder`` layout: where a rectified stereo recording keeps its files, and its calibration.

::

    <root>/<sequence>/left/<frame>.png|jpg|jpeg     rectified left images
    <root>/<sequence>/right/<frame>.png|jpg|jpeg    rectified right images, the same frame names
    <root>/<sequence>/calib.yaml                    the rectified camera (pixels at the stored image size)
    <root>/<sequence>/gt/<frame>.png|npy|pfm        optional ground truth: depth (m) or disparity (px)
    <root>/<sequence>/poses.txt                     optional: KITTI poses format, left camera to world

``calib.yaml``: ``fx``, ``fy``, ``cx``, ``cy`` (or ``K``, 3x3) and ``baseline`` (metres, > 0); optional ``width`` /
``height`` (the stored size, checked against the images), ``doffs`` (the principal points' x-difference in pixels,
Middlebury's: depth = fx B / (d + doffs)), ``gt`` (``depth`` or ``disparity``: what ``gt/`` holds) and
``gt_scale`` (16-bit PNG ground truth is value / gt_scale; default 256, as KITTI's). Ground-truth values of 0,
inf or nan are "no measurement". Frames sort naturally (``frame_2`` before ``frame_10``); a frame's number is its
name's last digit group (its position in the sorted order where names carry no unique numbers), so temporal
context skips no gap: frame 7 has no context frame 6 when ``6.png`` is missing.

The layout answers the questions :class:`superdepth.data.kitti.frames.StereoFrameDataset` asks of KITTI's
(``FrameLayout``), with camera 2 the left and camera 3 the right view. Everything read is checked by value, and
:meth:`StereoFolderLayout.check_sequences` reports every problem of a set of sequences in one error.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from PIL import Image

from superdepth.data.kitti.frames import IMAGE_EXTENSIONS, DirectoryCache
from superdepth.data.kitti.odometry import read_poses
from superdepth.errors import DataError
from superdepth.io.pfm import read_pfm

__all__ = [
    "CALIBRATION_FILE",
    "GT_KINDS",
    "StereoCalibration",
    "StereoFolderLayout",
    "natural_key",
    "read_stereo_calibration",
]

CALIBRATION_FILE = "calib.yaml"
POSES_FILE = "poses.txt"
GT_KINDS = ("depth", "disparity")
GT_EXTENSIONS = (".png", ".npy", ".pfm")
# The cameras of the KITTI-layout contract: 2 is the left (target) view, 3 its partner on the right.
VIEW_FOLDERS = {2: "left", 3: "right"}
_KNOWN_KEYS = {"fx", "fy", "cx", "cy", "K", "baseline", "width", "height", "doffs", "gt", "gt_scale"}
_DIGITS = re.compile(r"(\d+)")


def natural_key(name: str) -> list[Any]:
    """Sort key that orders digit groups by value: ``frame_2`` < ``frame_10``."""
    return [int(part) if part.isdigit() else part.lower() for part in _DIGITS.split(name)]


@dataclass(frozen=True)
class StereoCalibration:
    """A rectified stereo camera: ``K`` (3, 3) pixels at ``size`` (width, height; ``None`` where the file gives
    none), ``baseline`` metres, ``doffs`` pixels; ``gt`` / ``gt_scale`` describe the ground truth."""

    K: np.ndarray
    baseline: float
    path: Path
    size: tuple[int, int] | None = None
    doffs: float = 0.0
    gt: str = "depth"
    gt_scale: float = 256.0

    def disparity_offset(self, width: int) -> float:
        """``doffs`` as a fraction of the image width (the stated width, else ``width``, the images' own)."""
        return self.doffs / (self.size[0] if self.size is not None else width)

    def K_at(self, width: int, height: int) -> np.ndarray:
        """``K`` for the images resized to ``width`` x ``height`` (``K`` itself where the file states no size)."""
        if self.size is None or self.size == (width, height):
            return self.K.copy()
        sx, sy = width / self.size[0], height / self.size[1]
        K = self.K.copy()
        # Pixel centres at integers: u' = (u + 0.5) s - 0.5, as the loaders' resize.
        K[0, 0], K[0, 2] = K[0, 0] * sx, (K[0, 2] + 0.5) * sx - 0.5
        K[1, 1], K[1, 2] = K[1, 1] * sy, (K[1, 2] + 0.5) * sy - 0.5
        return K


def _number(config: dict[str, Any], key: str, path: Path, positive: bool = False) -> float:
    value = config[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DataError(f"{path}: {key}={value!r} must be a finite number")
    if positive and value <= 0:
        raise DataError(f"{path}: {key}={value!r} must be > 0")
    return float(value)


def read_stereo_calibration(path: str | Path) -> StereoCalibration:
    """Read and check a ``calib.yaml`` (module docstring); :class:`DataError` naming the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no calibration file (fx, fy, cx, cy or K, and baseline)")
    try:
        config = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise DataError(f"{path}{where}: not valid YAML ({getattr(error, 'problem', error)})") from None
    if not isinstance(config, dict):
        raise DataError(
            f"{path}: expected a mapping of keys (fx, fy, cx, cy, baseline, ...), got {type(config).__name__}"
        )
    unknown = sorted(set(config) - _KNOWN_KEYS)
    if unknown:
        raise DataError(f"{path}: unknown keys {unknown}; known: {', '.join(sorted(_KNOWN_KEYS))}")
    if "K" in config:
        if any(k in config for k in ("fx", "fy", "cx", "cy")):
            raise DataError(f"{path}: give K or fx, fy, cx, cy, not both")
        K = np.asarray(config["K"], dtype=object)
        if K.shape != (3, 3):
            raise DataError(f"{path}: K must be a 3x3 list of lists, got shape {K.shape}")
        try:
            K = K.astype(np.float64)
        except (TypeError, ValueError):
            raise DataError(f"{path}: K holds values that are not numbers") from None
        if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]):
            raise DataError(f"{path}: K must be finite with fx, fy > 0 and last row [0, 0, 1], got {K.tolist()}")
    else:
        missing = [k for k in ("fx", "fy", "cx", "cy") if k not in config]
        if missing:
            raise DataError(f"{path}: missing {', '.join(missing)} (pixels at the stored image size), or give K")
        fx, fy = _number(config, "fx", path, positive=True), _number(config, "fy", path, positive=True)
        cx, cy = _number(config, "cx", path), _number(config, "cy", path)
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    if "baseline" not in config:
        raise DataError(f"{path}: missing baseline (metres between the rectified camera centres)")
    baseline = _number(config, "baseline", path, positive=True)
    size = None
    if ("width" in config) != ("height" in config):
        raise DataError(f"{path}: give both width and height (the stored image size) or neither")
    if "width" in config:
        size = tuple(int(_number(config, key, path, positive=True)) for key in ("width", "height"))
    doffs = _number(config, "doffs", path) if "doffs" in config else 0.0
    gt = str(config.get("gt", "depth"))
    if gt not in GT_KINDS:
        raise DataError(f"{path}: gt={gt!r} must be one of {', '.join(GT_KINDS)} (what gt/ holds)")
    gt_scale = _number(config, "gt_scale", path, positive=True) if "gt_scale" in config else 256.0
    return StereoCalibration(K, baseline, path, size, doffs, gt, gt_scale)


@dataclass
class _Sequence:
    """One sequence's frames: frame number -> (stem, left file, right file), in order."""

    name: str
    frames: dict[int, str] = field(default_factory=dict)
    left: dict[str, Path] = field(default_factory=dict)
    right: dict[str, Path] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)


def _images(folder: Path) -> dict[str, Path]:
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file()}


def _frame_numbers(stems: list[str]) -> dict[int, str]:
    """Frame number -> stem: each name's last digit group where those are unique, else its sorted position."""
    ordered = sorted(stems, key=natural_key)
    numbers = [_DIGITS.findall(stem) for stem in ordered]
    if all(numbers) and len({int(n[-1]) for n in numbers}) == len(ordered):
        return {int(n[-1]): stem for n, stem in zip(numbers, ordered)}
    return dict(enumerate(ordered))


class StereoFolderLayout:
    """The files of ``<root>/<sequence>/...`` (module docstring), answering ``FrameLayout``'s questions."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).expanduser()
        self._sequences: dict[str, _Sequence] = {}
        self._calibrations: dict[str, StereoCalibration] = {}
        self._sizes: dict[str, tuple[tuple[int, int], str]] = {}
        self._poses: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ discovery
    def sequence_names(self) -> list[str]:
        """The sequences under ``root``: folders with a ``left/`` subfolder, sorted naturally."""
        if not self.root.is_dir():
            return []
        names = [p.name for p in self.root.iterdir() if (p / "left").is_dir()]
        return sorted(names, key=natural_key)

    def sequence(self, name: str) -> _Sequence:
        if name not in self._sequences:
            folder = self.folder_path(name)
            sequence = _Sequence(name)
            left, right = _images(folder / "left"), _images(folder / "right")
            if not left:
                sequence.problems.append(f"{folder / 'left'}: no images ({', '.join(IMAGE_EXTENSIONS)})")
            without_partner = sorted(set(left) - set(right), key=natural_key)
            if without_partner:
                shown = ", ".join(left[s].name for s in without_partner[:5])
                more = f" and {len(without_partner) - 5} more" if len(without_partner) > 5 else ""
                sequence.problems.append(f"{folder / 'right'}: no partner image for left {shown}{more}")
            stems = [s for s in left if s in right]
            sequence.frames = _frame_numbers(stems)
            sequence.left, sequence.right = left, right
            self._sequences[name] = sequence
        return self._sequences[name]

    def frames(self, name: str) -> list[int]:
        """The frame numbers of a sequence with both views, in order."""
        return sorted(self.sequence(name).frames)

    def check_sequences(self, names: Sequence[str]) -> None:
        """One :class:`DataError` listing every problem of ``names``: a missing sequence, images without partner,
        left and right of different sizes, a missing or malformed ``calib.yaml`` (naming the key), images of
        another size than the calibration states, a poses file that does not match the frames."""
        problems: list[str] = []
        for name in names:
            folder = self.folder_path(name)
            if not (folder / "left").is_dir():
                problems.append(f"{folder}: no such sequence (expected {folder / 'left'} and {folder / 'right'})")
                continue
            sequence = self.sequence(name)
            problems += sequence.problems
            try:
                calibration = self.calibration(name)
            except DataError as error:
                problems.append(str(error))
                calibration = None
            if sequence.frames:
                problems += self._size_problems(name, calibration)
            if (folder / POSES_FILE).is_file():
                try:
                    self._read_poses(name)
                except DataError as error:
                    problems.append(str(error))
        if problems:
            listed = "\n  ".join(problems)
            raise DataError(f"data.root={self.root}: {len(problems)} problem(s) with the stereo recording:\n  {listed}")

    def _size_problems(self, name: str, calibration: StereoCalibration | None) -> list[str]:
        """Left and right of one size, and that size the calibration's: checked on the first and last frames (the
        image headers only), then on every image as it is loaded."""
        sequence = self.sequence(name)
        frames = self.frames(name)
        problems = []
        for frame in {frames[0], frames[-1]}:
            stem = sequence.frames[frame]
            left, right = sequence.left[stem], sequence.right[stem]
            try:
                left_size, right_size = Image.open(left).size, Image.open(right).size
            except OSError as error:
                problems.append(f"{left}: unreadable image ({error})")
                continue
            if left_size != right_size:
                problems.append(
                    f"{right}: {right_size[0]}x{right_size[1]} px, but its left image {left.name} is "
                    f"{left_size[0]}x{left_size[1]} px"
                )
            if calibration is not None and calibration.size is not None and left_size != calibration.size:
                problems.append(
                    f"{left}: {left_size[0]}x{left_size[1]} px, but {calibration.path} states width x height "
                    f"{calibration.size[0]}x{calibration.size[1]}"
                )
        return problems

    # ------------------------------------------------------------------ FrameLayout
    def folder_path(self, folder: str) -> Path:
        return self.root / folder

    def image_dir(self, folder: str, camera: int) -> Path:
        return self.folder_path(folder) / VIEW_FOLDERS[camera]

    def image_path(self, folder: str, camera: int, frame: int) -> Path:
        sequence = self.sequence(folder)
        stem = sequence.frames.get(frame)
        if stem is None:
            return self.image_dir(folder, camera) / f"<frame {frame}>"
        return (sequence.left if camera == 2 else sequence.right)[stem]

    def calibration_files(self, folder: str) -> list[Path]:
        return [self.folder_path(folder) / CALIBRATION_FILE]

    def calibration(self, folder: str) -> StereoCalibration:
        if folder not in self._calibrations:
            self._calibrations[folder] = read_stereo_calibration(self.folder_path(folder) / CALIBRATION_FILE)
        return self._calibrations[folder]

    def intrinsics(self, folder: str, camera: int) -> np.ndarray:
        # Rectified: both views share one K, but for the principal point of the right one, doffs px further right
        # (Middlebury's cx1 - cx0; 0 unless the file says otherwise).
        calibration = self.calibration(folder)
        K = calibration.K.copy()
        if camera == 3:
            K[0, 2] += calibration.doffs
        return K

    def image_size(self, folder: str, camera: int) -> tuple[tuple[int, int], str]:
        if folder not in self._sizes:
            calibration = self.calibration(folder)
            if calibration.size is not None:
                self._sizes[folder] = (calibration.size, f"{calibration.path} (width, height)")
            else:
                first = self.image_path(folder, 2, self.frames(folder)[0])
                with Image.open(first) as image:
                    self._sizes[folder] = (image.size, f"the sequence's first left image {first}")
        return self._sizes[folder]

    def baseline(self, folder: str) -> float:
        return self.calibration(folder).baseline

    def pose_files(self, folder: str, frame: int) -> list[Path]:
        return [self.folder_path(folder) / POSES_FILE]

    def has_poses(self, folder: str, cache: DirectoryCache) -> bool:
        return (self.folder_path(folder) / POSES_FILE).is_file()

    def _read_poses(self, folder: str) -> np.ndarray:
        if folder not in self._poses:
            path = self.folder_path(folder) / POSES_FILE
            poses = read_poses(path)
            count = len(self.frames(folder))
            if len(poses) != count:
                raise DataError(
                    f"{path}: {len(poses)} poses for the {count} frames of {folder} (one per frame, in order)"
                )
            self._poses[folder] = poses
        return self._poses[folder]

    def camera_to_world(self, folder: str, camera: int, frame: int) -> np.ndarray:
        poses = self._read_poses(folder)
        left_to_world = poses[self.frames(folder).index(frame)]
        if camera == 2:
            return left_to_world
        right_to_left = np.eye(4)
        right_to_left[0, 3] = self.baseline(folder)  # the right camera sits B to the left camera's right
        return left_to_world @ right_to_left

    def gt_path(self, folder: str, frame: int) -> Path:
        stem = self.sequence(folder).frames.get(frame, f"<frame {frame}>")
        gt_dir = self.folder_path(folder) / "gt"
        for extension in GT_EXTENSIONS:
            if (gt_dir / f"{stem}{extension}").is_file():
                return gt_dir / f"{stem}{extension}"
        return gt_dir / f"{stem}.png"

    def has_gt(self, folder: str) -> bool:
        return (self.folder_path(folder) / "gt").is_dir()

    def gt_files(self, folder: str, camera: int, frame: int, source: str) -> list[Path]:
        return [self.gt_path(folder, frame)]

    def gt_depth(self, folder: str, camera: int, frame: int, source: str, vel_depth: bool = True) -> np.ndarray:
        """Ground-truth depth (H, W) float32 metres of a left frame at the stored size, 0 where none."""
        if camera != 2:
            raise ValueError(f"{folder}: ground truth belongs to the left view (camera 2), asked for camera {camera}")
        path = self.gt_path(folder, frame)
        calibration = self.calibration(folder)
        values = self._read_gt(path, calibration)
        expected, source_name = self.image_size(folder, 2)
        if values.shape != (expected[1], expected[0]):
            raise DataError(
                f"{path}: {values.shape[1]}x{values.shape[0]} px, but the images are {expected[0]}x{expected[1]} px "
                f"({source_name})"
            )
        valid = np.isfinite(values) & (values > 0)
        depth = np.zeros(values.shape, dtype=np.float32)
        if calibration.gt == "depth":
            depth[valid] = values[valid]
        else:
            disparity = values[valid] + calibration.doffs
            ok = disparity > 0
            converted = np.zeros(disparity.shape, dtype=np.float64)
            converted[ok] = calibration.K[0, 0] * calibration.baseline / disparity[ok]
            depth[valid] = converted
        return depth

    @staticmethod
    def _read_gt(path: Path, calibration: StereoCalibration) -> np.ndarray:
        if not path.is_file():
            raise DataError(f"{path}: no ground truth for this frame (gt/ holds {', '.join(GT_EXTENSIONS)} files)")
        suffix = path.suffix.lower()
        if suffix == ".npy":
            try:
                values = np.load(path, allow_pickle=False)
            except ValueError as error:
                raise DataError(f"{path}: not a pickle-free .npy ({error})") from None
        elif suffix == ".pfm":
            values = read_pfm(path)
        else:
            with Image.open(path) as image:
                values = np.asarray(image)
            if values.dtype != np.uint16 and not (values.dtype == np.int32 and image.mode == "I"):
                raise DataError(f"{path}: {image.mode} PNG; ground-truth PNGs are 16-bit (value / gt_scale)")
            values = values.astype(np.float64) / calibration.gt_scale
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 3 and values.shape[0] == 1:
            values = values[0]
        if values.ndim != 2:
            raise DataError(f"{path}: shape {values.shape}; expected a (H, W) map")
        return values
