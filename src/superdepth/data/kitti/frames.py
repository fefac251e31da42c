"""The stereo-frame dataset shared by the KITTI raw and odometry layouts.

A layout (``raw.RawLayout``, ``odometry.OdometryLayout``) says where files are; this module turns split entries
into samples: target image, stereo partner, temporal context frames, intrinsics at the training resolution,
baseline, ground-truth poses and depth where the layout has them. See ``superdepth.data.datamodule`` for the
sample / batch keys.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from PIL import Image, ImageOps
from torch.utils.data import Dataset

from superdepth.data.kitti.gt_npz import KEY_FORMAT, count_gt_npz, read_gt_npz_item, read_gt_npz_lines, split_line_text
from superdepth.data.kitti.splits import MissingFilesError, SplitEntry, check_files_exist, check_inside_root
from superdepth.data.transforms import (
    flip_with_swap,
    mirror_sample,
    resize_to_uint8,
    resized_intrinsics,
    uint8_to_float,
)
from superdepth.data.view_cache import ViewCache
from superdepth.errors import DataError

__all__ = ["DirectoryCache", "FrameLayout", "ResizedViews", "StereoFrameDataset", "read_rgb_image"]

log = logging.getLogger(__name__)

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")
EDGE_POLICIES = ("drop", "clamp")
FLIP_MODES = ("swap", "mirror")
README_HINT = "See 'Using KITTI' (docs/kitti.md) for the expected layout."
SIXTEEN_BIT_MODES = ("I;16", "I;16L", "I;16B", "I;16N")  # PIL's modes of a 16-bit grayscale PNG
EXIF_ORIENTATION = 0x0112  # the EXIF tag


def _sixteen_bit_to_rgb(values: np.ndarray, mode: str, path: Path) -> Image.Image:
    """An 8-bit RGB image from the pixels of a 16-bit grayscale one (``I;16*``, or ``I`` as PIL opens some).

    8-bit value = ``round(value / 257)``, so that 65535 -> 255 and an 8-bit image stored as 16 bit (``v * 257``)
    comes back exactly; PIL's own ``convert("RGB")`` clips at 255 instead (a bright 16-bit image reads all white).
    """
    values = values.astype(np.int64)
    if values.size and (values.min() < 0 or values.max() > 65535):
        raise OSError(
            f"cannot decode image {path}: mode {mode} values span {values.min()}..{values.max()}, outside 16 bit "
            "(0..65535); expected an 8- or 16-bit PNG or a JPEG"
        )
    gray = ((values + 128) // 257).astype(np.uint8)  # = round(values / 257), exact in integers
    return Image.fromarray(np.repeat(gray[:, :, None], 3, axis=2), mode="RGB")


def read_rgb_image(path: str | Path) -> Image.Image:
    """Decode an RGB image (PNG or JPEG) as 8-bit RGB, upright.

    The EXIF orientation tag is applied (a phone's JPEG is stored sideways and tagged), so the returned size is
    the displayed one. Grayscale and palette images become RGB; 16-bit grayscale PNGs are scaled to 8 bit
    (``round(value / 257)``); 16-bit colour PNGs PIL itself reduces to 8 bit. A corrupt or unreadable file, or
    one of another pixel format (32-bit, float), raises ``OSError`` naming it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    try:
        with Image.open(path) as image:
            if image.getexif().get(EXIF_ORIENTATION, 1) != 1:  # checked first: exif_transpose copies every image
                image = ImageOps.exif_transpose(image)
            mode = image.mode
            if mode not in SIXTEEN_BIT_MODES + ("I", "F"):
                return image.convert("RGB")
            values = np.asarray(image)
    except Exception as error:  # PIL raises several types (OSError, SyntaxError, ValueError) for corrupt data
        raise OSError(f"cannot decode image {path}: {error}") from error
    if mode == "F":
        raise OSError(f"cannot decode image {path}: 32-bit float pixels; expected an 8- or 16-bit PNG or a JPEG")
    return _sixteen_bit_to_rgb(values, mode, path)


class DirectoryCache:
    """Cached directory listings: existence checks and frame ranges without one ``stat`` per file."""

    def __init__(self) -> None:
        self._names: dict[Path, frozenset[str]] = {}
        self._frame_ranges: dict[Path, tuple[int, int] | None] = {}

    def names(self, directory: Path) -> frozenset[str]:
        if directory not in self._names:
            try:
                self._names[directory] = frozenset(os.listdir(directory))
            except (FileNotFoundError, NotADirectoryError):
                self._names[directory] = frozenset()
        return self._names[directory]

    def exists(self, path: Path) -> bool:
        return path.name in self.names(path.parent)

    def image_path(self, directory: Path, stem: str) -> Path:
        """The image ``stem.png`` / ``.jpg`` / ``.jpeg`` in ``directory`` (``.png`` if none exists)."""
        names = self.names(directory)
        for extension in IMAGE_EXTENSIONS:
            if stem + extension in names:
                return directory / (stem + extension)
        return directory / (stem + ".png")

    def frame_range(self, directory: Path) -> tuple[int, int] | None:
        """Smallest and largest frame index of the images in ``directory``, or ``None`` if it has none."""
        if directory not in self._frame_ranges:
            frames = [
                int(name.split(".")[0])
                for name in self.names(directory)
                if name.lower().endswith(IMAGE_EXTENSIONS) and name.split(".")[0].isdigit()
            ]
            self._frame_ranges[directory] = (min(frames), max(frames)) if frames else None
        return self._frame_ranges[directory]


class FrameLayout(Protocol):
    """Where one KITTI layout keeps its files. ``folder`` is a split entry's folder (raw drive or sequence)."""

    root: Path

    def folder_path(self, folder: str) -> Path: ...

    def image_dir(self, folder: str, camera: int) -> Path: ...

    def image_stem(self, frame: int) -> str: ...

    def calibration_files(self, folder: str) -> list[Path]: ...

    def intrinsics(self, folder: str, camera: int) -> np.ndarray: ...

    def image_size(self, folder: str, camera: int) -> tuple[tuple[int, int], str]:
        """``(width, height)`` in pixels that ``intrinsics`` is valid at, and where that size comes from (for
        messages)."""
        ...

    def baseline(self, folder: str) -> float: ...

    def pose_files(self, folder: str, frame: int) -> list[Path]: ...

    def has_poses(self, folder: str, cache: DirectoryCache) -> bool: ...

    def camera_to_world(self, folder: str, camera: int, frame: int) -> np.ndarray: ...

    def gt_files(self, folder: str, camera: int, frame: int, source: str) -> list[Path]: ...

    def gt_depth(self, folder: str, camera: int, frame: int, source: str, vel_depth: bool = True) -> np.ndarray: ...


class ResizedViews(Protocol):
    """Views already at the training size, instead of decoding and resizing: the on-disk cache
    :class:`superdepth.data.resized_cache.ResizedImageCache` (not imported here: it imports this module's
    ``read_rgb_image``, the decode it must share with the loaders)."""

    width: int
    height: int

    def load(self, source: Path) -> tuple[torch.Tensor, tuple[int, int]]:
        """``(3, height, width)`` uint8 view of ``source`` and the ``(width, height)`` it decodes to, pixels."""
        ...


@dataclass(frozen=True)
class _Sample:
    entry: SplitEntry
    index: int  # position of the entry in the split file's entries, the row of an exported GT file
    context_frames: tuple[int, ...]


class StereoFrameDataset(Dataset):
    """Stereo samples with optional temporal context, from split entries of a KITTI layout.

    Args:
        layout: where the files are.
        entries: split entries (``read_split_file``).
        height, width: training resolution, pixels; images are resized and intrinsics rescaled to it. Every
            image must have the size its calibration is valid at (``layout.image_size``), else ``DataError``:
            K is scaled from that size, so an image of another size would get a wrong focal length.
        context_offsets: frame offsets of the temporal context, e.g. ``(-1, 1)``; ``()`` for none.
        context_stereo: also load the stereo partner of every context frame (forced on when flipping with
            context in ``"swap"`` mode, since that flip swaps the two cameras).
        edge_policy: context frames beyond a drive's first / last frame: ``"drop"`` the sample (the count is
            logged) or ``"clamp"`` to the nearest existing frame (a zero-motion context).
        gt: ground-truth depth: ``None``, ``"velodyne"``, ``"dense_png"`` or a path to an exported ``.npz``.
        vel_depth: for ``gt="velodyne"``: velodyne x as depth (the standard export) or camera z (``False``).
        poses: ground-truth poses ``pose`` / ``context_pose``: ``"auto"`` (if every folder has them), ``True``
            (required) or ``False``.
        flip_probability: probability of a flip per sample (training augmentation).
        flip_mode: ``"swap"``: mirror every view and swap target and partner (the stereo loss's flip, the
            sample stays canonical); ``"mirror"``: mirror every view without the swap, so the partner ends up on
            the target's left. ``"mirror"`` is for the temporal loss alone (the pose stage with a frozen depth
            net): it needs no partner images of the context frames, two images fewer per triplet to decode.
        validate: check every referenced file up front (one error listing all missing ones).
        view_cache_mb: keep up to this many MiB of decoded, resized views in each loading process
            (:class:`~superdepth.data.view_cache.ViewCache`; 0: decode every time). Identical samples either way.
        resized_cache: read views from this cache of images pre-resized to ``width x height`` (``data.resized_cache``,
            :class:`~superdepth.data.resized_cache.ResizedImageCache`) instead of decoding the full-size files;
            ``None``: decode. Identical samples either way.
    """

    def __init__(
        self,
        layout: FrameLayout,
        entries: Sequence[SplitEntry],
        *,
        height: int,
        width: int,
        context_offsets: Sequence[int] = (),
        context_stereo: bool = False,
        edge_policy: str = "drop",
        gt: str | Path | None = None,
        vel_depth: bool = True,
        poses: bool | str = "auto",
        flip_probability: float = 0.0,
        flip_mode: str = "swap",
        validate: bool = True,
        view_cache_mb: float = 0,
        resized_cache: ResizedViews | None = None,
    ):
        if edge_policy not in EDGE_POLICIES:
            raise ValueError(f"edge_policy must be one of {EDGE_POLICIES}, got {edge_policy!r}")
        if not (isinstance(height, int) and isinstance(width, int)) or height <= 0 or width <= 0:
            raise ValueError(f"height and width must be positive integers, got {height!r} x {width!r}")
        if not 0.0 <= flip_probability <= 1.0:
            raise ValueError(f"flip_probability must be in [0, 1], got {flip_probability}")
        if flip_probability > 0 and gt is not None:
            raise ValueError("flip_probability > 0 with gt: the flip swaps cameras, and ground truth is per camera")
        if flip_mode not in FLIP_MODES:
            raise ValueError(f"flip_mode must be one of {FLIP_MODES}, got {flip_mode!r}")
        if poses not in (True, False, "auto"):
            raise ValueError(f"poses must be True, False or 'auto', got {poses!r}")
        if resized_cache is not None and (resized_cache.width, resized_cache.height) != (width, height):
            raise ValueError(
                f"resized_cache holds {resized_cache.width}x{resized_cache.height} views, the dataset loads "
                f"{width}x{height}"
            )
        offsets = tuple(int(o) for o in context_offsets)
        if 0 in offsets:
            raise ValueError(f"context_offsets must not contain 0 (the target itself), got {offsets}")
        self.layout = layout
        self.height, self.width = height, width
        self.context_offsets = offsets
        self.context_stereo = bool(context_stereo or (flip_probability > 0 and offsets and flip_mode == "swap"))
        self.edge_policy = edge_policy
        self.flip_probability = flip_probability
        self.flip_mode = flip_mode
        self.gt_source, self.gt_npz = self._parse_gt(gt)
        self.vel_depth = bool(vel_depth)
        self._cache = DirectoryCache()
        self._views = ViewCache(view_cache_mb, key="data.view_cache_mb")
        self._resized = resized_cache
        # K at the training size by (folder, camera, the raw K it was scaled from): the partner view is loaded
        # with the target's K_raw, whose scaled K must not be served to that camera as a target.
        self._scaled_K: dict[tuple[str, int, bytes], torch.Tensor] = {}
        self._disparity_offsets: dict[str, float] = {}
        self._gt_file = None  # opened lazily per worker process
        self._gt_file_pid = None

        entries = list(entries)
        if not entries:
            raise ValueError("entries is empty: a dataset needs at least one split entry")
        check_inside_root(entries, layout.root, lambda entry: layout.folder_path(entry.folder))
        # Lines, not samples: files in split order (GT, predictions) hold one map per line, dropped ones included.
        self.num_split_lines = len(entries)
        self.samples, dropped = self._resolve_context(entries)
        if dropped:
            log.info(
                "%s: dropped %d of %d samples whose context frames %s fall outside their drive",
                entries[0].split_file,
                dropped,
                len(entries),
                offsets,
            )
        if not self.samples:
            raise ValueError(f"{entries[0].split_file}: no samples left after dropping those without context frames")
        folders = sorted({s.entry.folder for s in self.samples})
        if poses == "auto":
            poses = all(layout.has_poses(folder, self._cache) for folder in folders)
        self.with_poses = bool(poses)
        if self.gt_npz is not None:
            self._check_gt_npz(entries)
        if validate:
            self.validate()

    @staticmethod
    def _parse_gt(gt: str | Path | None) -> tuple[str | None, Path | None]:
        if gt is None:
            return None, None
        if str(gt) in ("velodyne", "dense_png"):
            return str(gt), None
        path = Path(gt)
        if path.suffix != ".npz":
            raise ValueError(f"gt must be None, 'velodyne', 'dense_png' or a path to an .npz file, got {gt!r}")
        return None, path

    def _resolve_context(self, entries: list[SplitEntry]) -> tuple[list[_Sample], int]:
        samples, dropped = [], 0
        for index, entry in enumerate(entries):
            frame_range = self._cache.frame_range(self.layout.image_dir(entry.folder, entry.camera))
            if not self.context_offsets or frame_range is None:
                # No listing: validation reports the missing folder / files.
                samples.append(_Sample(entry, index, tuple(entry.frame + o for o in self.context_offsets)))
                continue
            first, last = frame_range
            wanted = [entry.frame + o for o in self.context_offsets]
            if self.edge_policy == "drop" and any(f < first or f > last for f in wanted):
                dropped += 1
                continue
            samples.append(_Sample(entry, index, tuple(min(max(f, first), last) for f in wanted)))
        return samples, dropped

    def _image_path(self, folder: str, camera: int, frame: int) -> Path:
        return self._cache.image_path(self.layout.image_dir(folder, camera), self.layout.image_stem(frame))

    def _required_files(self, sample: _Sample) -> list[Path]:
        entry = sample.entry
        camera, partner = entry.camera, 5 - entry.camera
        files = [
            self._image_path(entry.folder, camera, entry.frame),
            self._image_path(entry.folder, partner, entry.frame),
        ]
        for frame in sample.context_frames:
            files.append(self._image_path(entry.folder, camera, frame))
            if self.context_stereo:
                files.append(self._image_path(entry.folder, partner, frame))
        files += self.layout.calibration_files(entry.folder)
        if self.with_poses:
            for frame in (entry.frame,) + sample.context_frames:
                files += self.layout.pose_files(entry.folder, frame)
        if self.gt_source is not None:
            files += self.layout.gt_files(entry.folder, camera, entry.frame, self.gt_source)
        return files

    def image_files(self) -> list[Path]:
        """Every image file the samples read (targets, partners, context frames and, where loaded, their partners),
        each once, sorted: what a cache of resized views must hold for this dataset."""
        files = set()
        for sample in self.samples:
            folder, camera = sample.entry.folder, sample.entry.camera
            cameras = (camera, 5 - camera)
            files.update(self._image_path(folder, c, sample.entry.frame) for c in cameras)
            for frame in sample.context_frames:
                files.update(self._image_path(folder, c, frame) for c in cameras[: 2 if self.context_stereo else 1])
        return sorted(files)

    def validate(self) -> None:
        """Check the files up front: every referenced file exists, and each folder's calibration (and poses) read.

        Raises:
            MissingFilesError: listing every missing file with its split-file line.
            CalibrationError, DataError: a folder's calibration, image-size reference or poses file is malformed
                (names the file). Read here rather than at the first batch, inside a loader worker.
        """
        by_entry = {s.entry: s for s in self.samples}
        check_files_exist(
            by_entry,
            lambda entry: self._required_files(by_entry[entry]),
            lambda entry: self.layout.folder_path(entry.folder),
            hint=README_HINT,
            exists=self._cache.exists,
        )
        first_of_folder = {}
        for sample in self.samples:
            first_of_folder.setdefault(sample.entry.folder, sample.entry)
        for folder, entry in first_of_folder.items():
            for camera in (entry.camera, 5 - entry.camera):
                self.layout.intrinsics(folder, camera)
                self.layout.image_size(folder, camera)
            if self.with_poses:
                self.layout.camera_to_world(folder, entry.camera, entry.frame)  # reads and checks the poses

    def _check_gt_npz(self, entries: Sequence[SplitEntry]) -> None:
        """The exported file holds one map per line of the split, written from the same lines in the same order
        (a map is looked up by its line's position, so a file of another split of the same length would score
        every image against another image's depths)."""
        if not self.gt_npz.is_file():
            raise MissingFilesError(f"ground-truth file not found: {self.gt_npz}", [])
        count = count_gt_npz(self.gt_npz)
        if count != len(entries):
            raise ValueError(
                f"{self.gt_npz} holds {count} depth maps but split {entries[0].split_file} has "
                f"{len(entries)} lines; export it from the same split (superdepth-export-gt)"
            )
        recorded = read_gt_npz_lines(self.gt_npz)
        if recorded is None:
            log.warning("%s records no split lines: only its number of maps was checked against the split", self.gt_npz)
            return
        for index, (line, entry) in enumerate(zip(recorded, entries)):
            expected = split_line_text(entry.folder, entry.frame, entry.side)
            if line != expected:
                raise DataError(
                    f"{self.gt_npz}: depth map {index} is of {line!r} but line {entry.line_number} of "
                    f"{entry.split_file} is {expected!r}; export it from this split (superdepth-export-gt)"
                )

    def _check_gt_depth(self, depth: np.ndarray, sample: _Sample, where: str) -> np.ndarray:
        """``depth`` if it is a 2-D map of the image's size (the metrics scale the focal length to the map's width
        and compare it pixel for pixel with the prediction resized to it), finite and >= 0 (0 = no measurement),
        else a ``DataError`` naming ``where``."""
        (width, height), source = self.layout.image_size(sample.entry.folder, sample.entry.camera)
        if depth.ndim != 2 or depth.shape != (height, width):
            size = f"{depth.shape[1]}x{depth.shape[0]} px" if depth.ndim == 2 else f"of shape {tuple(depth.shape)}"
            raise DataError(
                f"{where} is {size}, but {source} is {width}x{height} px; "
                "ground truth must cover the whole image (not a crop)"
            )
        non_finite = int(np.count_nonzero(~np.isfinite(depth)))
        if non_finite:
            raise DataError(f"{where} holds {non_finite} non-finite value(s); depths are metres, 0 where none")
        negative = int(np.count_nonzero(depth < 0))
        if negative:
            raise DataError(f"{where} holds {negative} negative depth(s); depths are metres, 0 where none")
        return depth

    def __len__(self) -> int:
        return len(self.samples)

    def _load_view(self, folder: str, camera: int, frame: int, K_raw: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """``(3, H, W)`` float32 view in [0, 1] at the training size and ``(3, 3)`` K at that size."""
        key, K_key = (folder, camera, frame), (folder, camera, np.asarray(K_raw, dtype=np.float64).tobytes())
        view, K = self._views.get(key), self._scaled_K.get(K_key)
        if view is None or K is None:
            path = self._image_path(folder, camera, frame)
            if self._resized is not None:
                # The cache records each source's decoded size, so the check below holds for cached views too.
                view, size = self._resized.load(path)
            else:
                image = read_rgb_image(path)
                size = image.size
            expected, source = self.layout.image_size(folder, camera)
            if size != expected:
                # A rectified calibration holds at its own image size only: scaling K from that size to the training
                # size would give this image a wrong focal length (an 80x24 image in a 160x48 drive: twice the focal).
                raise DataError(
                    f"{path}: image is {size[0]}x{size[1]} px, but {source} is "
                    f"{expected[0]}x{expected[1]} px; "
                    "every image of a drive must have its calibration's size"
                )
            if self._resized is None:
                view = resize_to_uint8(image, self.width, self.height)
            K = resized_intrinsics(K_raw, expected, self.width, self.height)
            self._views.put(key, view)
            self._scaled_K[K_key] = K
        return uint8_to_float(view), K.clone()

    def _disparity_offset(self, folder: str) -> float:
        """``(cx_right - cx_left) / W`` of a folder's rectified pair: 0 for KITTI (both views share one K), the
        calibration's ``doffs`` / width for a stereo folder. A fraction of width is the same at the training size,
        and mirroring or swapping the views leaves it as it is (the difference of the two mirrored cx is the same)."""
        if folder not in self._disparity_offsets:
            (width, _), _ = self.layout.image_size(folder, 2)
            cx_left, cx_right = self.layout.intrinsics(folder, 2)[0, 2], self.layout.intrinsics(folder, 3)[0, 2]
            self._disparity_offsets[folder] = float(cx_right - cx_left) / width
        return self._disparity_offsets[folder]

    def _gt_depth(self, sample: _Sample) -> np.ndarray:
        entry = sample.entry
        if self.gt_npz is not None:
            if self._gt_file is None or self._gt_file_pid != os.getpid():
                self._gt_file = np.load(self.gt_npz, allow_pickle=False)
                self._gt_file_pid = os.getpid()
            depth = read_gt_npz_item(self._gt_file, sample.index, self.gt_npz)
            where = f"{self.gt_npz}: depth map {sample.index} ({KEY_FORMAT.format(sample.index)!r})"
            return self._check_gt_depth(depth, sample, where)
        depth = self.layout.gt_depth(entry.folder, entry.camera, entry.frame, self.gt_source, vel_depth=self.vel_depth)
        files = self.layout.gt_files(entry.folder, entry.camera, entry.frame, self.gt_source)
        where = f"{files[0]}: ground-truth depth" if files else f"{entry.split_file}:{entry.line_number}: ground truth"
        return self._check_gt_depth(depth, sample, where)

    def __getitem__(self, index: int) -> dict[str, object]:
        sample = self.samples[index]
        entry = sample.entry
        folder, camera, partner = entry.folder, entry.camera, 5 - entry.camera
        K_raw = self.layout.intrinsics(folder, camera)
        image, K = self._load_view(folder, camera, entry.frame, K_raw)
        stereo, _ = self._load_view(folder, partner, entry.frame, K_raw)
        out: dict[str, object] = {
            "image": image,
            "stereo": stereo,
            "K": K,
            "baseline": torch.tensor(self.layout.baseline(folder), dtype=torch.float32),
            "disparity_offset": torch.tensor(self._disparity_offset(folder), dtype=torch.float32),
        }
        if sample.context_frames:
            out["context"] = torch.stack([self._load_view(folder, camera, f, K_raw)[0] for f in sample.context_frames])
            if self.context_stereo:
                out["context_stereo"] = torch.stack(
                    [self._load_view(folder, partner, f, K_raw)[0] for f in sample.context_frames]
                )
        if self.with_poses:
            target_to_world = self.layout.camera_to_world(folder, camera, entry.frame)
            out["pose"] = torch.from_numpy(target_to_world).float()
            if sample.context_frames:
                context_pose = [
                    np.linalg.inv(self.layout.camera_to_world(folder, camera, f)) @ target_to_world
                    for f in sample.context_frames
                ]
                out["context_pose"] = torch.from_numpy(np.stack(context_pose)).float()
        if self.gt_source is not None or self.gt_npz is not None:
            out["gt_depth"] = torch.from_numpy(np.ascontiguousarray(self._gt_depth(sample), dtype=np.float32))[None]
        out["drive"] = folder
        out["frame"] = torch.tensor(entry.frame, dtype=torch.int64)
        out["camera"] = torch.tensor(camera, dtype=torch.int64)
        out["mirrored"] = torch.tensor(False)
        out["index"] = torch.tensor(sample.index, dtype=torch.int64)
        if camera == 3:
            # A right-camera target has its partner on the left; mirroring makes the sample canonical.
            out = mirror_sample(out)
        if self.flip_probability > 0 and torch.rand(()) < self.flip_probability:
            out = flip_with_swap(out) if self.flip_mode == "swap" else mirror_sample(out)
        return out
