"""Reading the pickle-free ground-truth depth files that ``superdepth-export-gt`` writes.

One ``.npz`` per split, one float32 ``(H, W)`` depth map in metres per split line under the key
``depth_00000``, ``depth_00001``, ... (the line's position), and the split's lines under ``lines``
(:func:`split_line_text`, which the dataset compares with the split it evaluates). A module of its own, with no
import from the rest of the package, because both the dataset (``frames``) and the exporter (``export_gt``, which
builds on the raw layout and so on ``frames``) read these files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["KEY_FORMAT", "count_gt_npz", "read_gt_npz", "read_gt_npz_item", "read_gt_npz_lines", "split_line_text"]

KEY_FORMAT = "depth_{:05d}"


def split_line_text(folder: str, frame: int, side: str) -> str:
    """A split line as the exported file records it: ``"<folder> <frame> <side>"``, the frame without padding, so
    that lines written another way (``0000000069`` for ``69``) compare equal."""
    return f"{folder} {frame} {side}"


def _check_readable(npz: np.lib.npyio.NpzFile, path: Path) -> None:
    if "data" in npz.files and not any(name.startswith("depth_") for name in npz.files):
        raise ValueError(
            f"{path} looks like a monodepth2 gt_depths.npz (a pickled object array under 'data'); superdepth reads "
            f"only pickle-free files: re-export it with superdepth-export-gt"
        )


def count_gt_npz(path: str | Path) -> int:
    """Number of depth maps in an exported ground-truth file."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as npz:
        _check_readable(npz, path)
        return sum(name.startswith("depth_") for name in npz.files)


def read_gt_npz_lines(path: str | Path) -> list[str] | None:
    """The split lines an exported file was written from (:func:`split_line_text`), or None where it has none."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as npz:
        _check_readable(npz, path)
        if "lines" not in npz.files:
            return None
        return [str(line) for line in npz["lines"]]


def read_gt_npz_item(npz: np.lib.npyio.NpzFile, index: int, path: str | Path) -> np.ndarray:
    """Depth map ``index`` (a split-line position) of an opened exported file, ``(H, W)`` float32 metres."""
    key = KEY_FORMAT.format(index)
    if key not in npz.files:
        _check_readable(npz, Path(path))
        raise KeyError(f"{path} has no depth map {index} (key {key!r})")
    return npz[key]


def read_gt_npz(path: str | Path) -> list[np.ndarray]:
    """All depth maps of an exported ground-truth file, in split order."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as npz:
        _check_readable(npz, path)
        count = sum(name.startswith("depth_") for name in npz.files)
        return [read_gt_npz_item(npz, i, path) for i in range(count)]
