"""Prediction files that ``superdepth-eval predictions=PATH`` scores: another method's maps, read as data.

A ``.npz`` with one map per key ``depth_00000`` ... in split order, or one stacked ``(N, H, W)`` / ``(N, 1, H, W)``
array in a ``.npy`` (monodepth2's ``evaluate_depth.py --save_pred_disps`` file) or a single-array ``.npz``; read
with pickles refused, memory-mapped, each map checked finite. Disparities become depth as monodepth2 does it.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from superdepth.errors import DataError

__all__ = ["PredictionsFile", "check_prediction_count", "prediction_depth"]

# Below any disparity a method writes (pixels, fractions of width, sigmoid outputs); 0 (infinitely far) then
# inverts to a large finite depth that max_depth caps, without overflowing float64 after a scale.
_DISPARITY_FLOOR = 1e-12
_KEY_PREFIX = "depth_"


class PredictionsFile:
    """An opened ``predictions=`` file: one ``(h, w)`` map per split position.

    Either one map per ``depth_00000`` ... key of a ``.npz`` (``stacked`` false), or one ``(N, H, W)`` /
    ``(N, 1, H, W)`` array of a ``.npy`` or a single-array ``.npz`` (``stacked`` true). ``label`` names the
    file (and key) in errors.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.label = f"predictions={path}"
        self._npz: Any = None
        self._array: np.ndarray | None = None
        try:
            # By content, not suffix. Memory-mapped: a KITTI split at full resolution is a few hundred MB, read
            # one map at a time.
            loaded = np.load(path, allow_pickle=False, mmap_mode="r")
            if isinstance(loaded, np.ndarray):
                self._set_array(loaded)
                return
            self._npz = loaded
            keys = list(loaded.files)
            self.count = sum(name.startswith(_KEY_PREFIX) for name in keys)
            self.stacked = False
            if self.count == 0 and len(keys) == 1:
                self.label = f"predictions={path} key {keys[0]!r}"
                self._set_array(loaded[keys[0]])
            elif self.count == 0:
                raise DataError(
                    f"predictions={path}: keys {keys[:5]}{' ...' if len(keys) > 5 else ''}; expected depth_00000, "
                    "depth_00001, ... (one map each) or a single (N, H, W) array"
                )
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as error:
            self.close()
            if isinstance(error, DataError):
                raise
            # allow_pickle=False refuses object arrays, e.g. monodepth2's gt_depths.npz ('data').
            raise DataError(f"predictions={path}: not a pickle-free .npy or .npz ({error})") from None

    def _set_array(self, array: np.ndarray) -> None:
        if array.ndim == 4 and array.shape[1] == 1:
            array = array[:, 0]
        if array.ndim != 3:
            raise DataError(f"{self.label}: shape {tuple(array.shape)}; expected (N, H, W) or (N, 1, H, W)")
        if min(array.shape) < 1:
            raise DataError(f"{self.label}: shape {tuple(array.shape)}; N, H and W must be >= 1")
        if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
            raise DataError(f"{self.label}: dtype {array.dtype}; expected real numbers")
        self._array, self.stacked, self.count = array, True, int(array.shape[0])

    def item(self, index: int) -> np.ndarray:
        """Map ``index`` (a split position) as ``(h, w)`` float64, checked finite and non-empty."""
        # superdepth.data.kitti pulls in kornia (~0.3 s): kept off the start-up of superdepth-eval
        from superdepth.data.kitti.gt_npz import read_gt_npz_item

        if self._array is not None:
            name = f"{self.label} map {index}"
            values = np.array(self._array[index], dtype=np.float64)
        else:
            name = f"{self.label} key {_KEY_PREFIX}{index:05d}"
            try:
                values = np.asarray(read_gt_npz_item(self._npz, index, self.path), dtype=np.float64)
            except KeyError as error:
                raise DataError(f"{error.args[0]}; its keys run depth_00000 ... in split order") from None
            if values.ndim == 3 and values.shape[0] == 1:
                values = values[0]
            if values.ndim != 2:
                raise DataError(f"{name}: shape {tuple(values.shape)}; expected (H, W) or (1, H, W)")
        if min(values.shape) < 1:
            raise DataError(f"{name}: shape {tuple(values.shape)}; H and W must be >= 1")
        if not np.isfinite(values).all():
            raise DataError(f"{name}: {int((~np.isfinite(values)).sum())} non-finite values")
        return values

    def close(self) -> None:
        if self._npz is not None:
            self._npz.close()
            self._npz = None

    def __enter__(self) -> PredictionsFile:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def prediction_depth(values: np.ndarray, kind: str, scale: float, gt_size: tuple[int, int]) -> torch.Tensor:
    """One prediction map as the metric's ``(1, 1, h, w)`` float64 depth.

    Args:
        values: ``(h, w)`` depth in metres, or disparity (inverse depth up to a scale, >= 0).
        kind: ``"depth"`` or ``"disparity"``.
        scale: factor on the depth (monodepth2's ``pred_depth_scale_factor``).
        gt_size: ``(H, W)`` of the ground truth.

    Returns:
        ``(1, 1, h, w)`` depth for ``"depth"`` (the metric resizes it), ``(1, 1, H, W)`` for ``"disparity"``.
    """
    pred = torch.from_numpy(values).reshape(1, 1, *values.shape)
    if kind == "depth":
        return pred * scale
    if (pred < 0).any():
        raise ValueError(f"{int((pred < 0).sum())} negative disparities (min {float(pred.min()):g})")
    # monodepth2's order (cv2.resize, bilinear, of the disparity; then 1 / disparity): resizing depth instead
    # would blend across depth edges differently and give other numbers.
    if tuple(pred.shape[-2:]) != tuple(gt_size):
        pred = F.interpolate(pred, size=gt_size, mode="bilinear", align_corners=False)
    return scale / pred.clamp(min=_DISPARITY_FLOOR)


def check_prediction_count(predictions: PredictionsFile, dataset: Any) -> None:
    """One map per split line (maps are read by split position): as many as the split has lines, which is
    more than the test images where the dataset dropped lines whose ``test_context_offsets`` frames fall outside
    their drive."""
    lines = int(getattr(dataset, "num_split_lines", len(dataset)))
    if predictions.count == lines:
        return
    dropped = f", {lines - len(dataset)} of them dropped from scoring" if lines != len(dataset) else ""
    raise DataError(
        f"{predictions.label}: {predictions.count} maps for the {lines} lines of the split{dropped} "
        f"({len(dataset)} test images); one map per split line, in split order"
    )
