"""Split files: the common raw format ``<date>/<drive>_sync <frame> <l|r>`` and the odometry ``<seq> <frame> <l|r>``.

The frame index may be zero-padded or not; the side defaults to ``l`` when a line has only two fields. The
image-path lines of Godard et al. 2017 (``<date>/<drive>_sync/image_02/data/<frame>.jpg <right image>``, the
original 22,600 / 888 / 697 Eigen files) are read too, as the sample of their first image.
Validation checks every referenced file up front and reports all missing ones, with split-file line numbers,
in one error. A split names folders inside the data root only: an absolute folder or a ``..`` is refused when the
file is read, and any folder whose path leads outside the root when a dataset is built (symlinks inside the
root are the root owner's and are followed).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from superdepth.errors import DataError, SuperDepthError

__all__ = [
    "MissingFilesError",
    "SplitEntry",
    "check_files_exist",
    "check_inside_root",
    "is_decimal",
    "read_split_file",
]

SIDE_TO_CAMERA = {"l": 2, "r": 3}


@dataclass(frozen=True)
class SplitEntry:
    """One line of a split file.

    Attributes:
        folder: raw layout: ``<date>/<date>_drive_NNNN_sync``; odometry layout: the two-digit sequence ``"09"``.
        frame: frame index.
        side: ``"l"`` (camera 2 is the target) or ``"r"`` (camera 3).
        line_number: 1-based line in ``split_file``.
        split_file: the file the entry came from.
    """

    folder: str
    frame: int
    side: str
    line_number: int
    split_file: Path

    @property
    def camera(self) -> int:
        """KITTI camera index of the target view: 2 for ``l``, 3 for ``r``."""
        return SIDE_TO_CAMERA[self.side]

    @property
    def date(self) -> str:
        """Recording date of a raw entry (``2011_09_26``)."""
        return self.folder.split("/")[0]

    @property
    def where(self) -> str:
        """``file:line`` for messages."""
        return f"{self.split_file}:{self.line_number}"


def is_decimal(text: str) -> bool:
    """``text`` is a non-negative integer in ASCII digits. ``str.isdigit`` alone also takes '²' (which ``int``
    refuses) and '٣' or '１' (which ``int`` reads as 3 and 1)."""
    return text.isascii() and text.isdigit()


def read_split_file(path: str | Path, layout: str = "raw") -> list[SplitEntry]:
    """Read a split file.

    Args:
        path: the split file.
        layout: ``"raw"`` (first field ``<date>/<drive>_sync``) or ``"odometry"`` (first field a sequence number,
            stored zero-padded to two digits).

    Raises:
        FileNotFoundError: the file does not exist.
        DataError: a malformed line, an absolute folder or one with ``..`` (names the file and line), or an
            empty split.
    """
    if layout not in ("raw", "odometry"):
        raise ValueError(f"layout must be 'raw' or 'odometry', got {layout!r}")
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"split file not found: {path}")
    entries = []
    for line_number, line in enumerate(path.read_text().splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        where = f"{path}:{line_number}"
        if layout == "raw" and "/image_0" in fields[0]:
            entries.append(_image_path_entry(fields[0], line_number, path))
            continue
        if len(fields) not in (2, 3):
            raise DataError(f"{where}: expected '<folder> <frame> [l|r]', got {line.strip()!r}")
        folder, frame_text = fields[0], fields[1]
        side = fields[2] if len(fields) == 3 else "l"
        if side not in SIDE_TO_CAMERA:
            raise DataError(f"{where}: side must be 'l' or 'r', got {side!r}")
        if not is_decimal(frame_text):
            raise DataError(f"{where}: frame index must be a non-negative integer, got {frame_text!r}")
        if layout == "odometry":
            if not is_decimal(folder):
                raise DataError(f"{where}: odometry sequence must be a number such as '09', got {folder!r}")
            folder = f"{int(folder):02d}"
        else:
            _check_relative(folder, where)
            if folder.count("/") != 1 or not folder.split("/")[1]:
                raise DataError(f"{where}: raw folder must look like '<date>/<date>_drive_NNNN_sync', got {folder!r}")
        entries.append(SplitEntry(folder.rstrip("/"), int(frame_text), side, line_number, path))
    if not entries:
        raise DataError(f"split file {path} has no entries")
    return entries


def _check_relative(folder: str, where: str) -> None:
    """A split's folder is relative to the data root and stays below it: no absolute path, no ``..``."""
    if Path(folder).is_absolute() or ".." in Path(folder).parts:
        raise DataError(f"{where}: folder {folder!r} must be relative to the data root, without '..' or a leading '/'")


def _image_path_entry(image_path: str, line_number: int, split_file: Path) -> SplitEntry:
    """An entry from a Godard-2017 line ``<date>/<drive>_sync/image_02/data/<frame>.jpg [<right image>]``."""
    folder, _, rest = image_path.partition("/image_0")
    camera_text, _, name = rest.partition("/data/")
    stem = name.rsplit(".", 1)[0]
    _check_relative(folder, f"{split_file}:{line_number}")
    if camera_text not in ("2", "3") or not is_decimal(stem) or folder.count("/") != 1:
        raise DataError(
            f"{split_file}:{line_number}: expected '<date>/<drive>_sync/image_02/data/<frame>.<ext>', "
            f"got {image_path!r}"
        )
    return SplitEntry(folder, int(stem), "l" if camera_text == "2" else "r", line_number, split_file)


class MissingFilesError(SuperDepthError, FileNotFoundError):
    """Files referenced by a split do not exist. ``missing`` holds ``(entry, path)`` pairs, all of them."""

    def __init__(self, message: str, missing: list[tuple[SplitEntry, Path]]):
        super().__init__(message)
        self.missing = missing


def check_inside_root(entries: Iterable[SplitEntry], root: str | Path, folder_of: Callable[[SplitEntry], Path]) -> None:
    """Raise one :class:`DataError` naming every split line whose folder resolves outside ``root``.

    Paths are made absolute and normalised lexically (``..`` collapsed, symlinks not followed): the split file
    is data and must not reach out of the root by its text, while symlinks inside the root were put there
    by the root's owner (a KITTI tree assembled from drives on several disks) and are followed as they are.
    Resolved once per folder.
    """
    resolved_root = _lexical(Path(root))
    resolved: dict[str, Path | None] = {}  # folder -> where it resolves to if outside the root, else None
    outside: dict[tuple[Path, str], list[int]] = {}
    for entry in entries:
        if entry.folder not in resolved:
            folder = _lexical(folder_of(entry))
            resolved[entry.folder] = None if folder.is_relative_to(resolved_root) else folder
        if resolved[entry.folder] is not None:
            outside.setdefault((entry.split_file, entry.folder), []).append(entry.line_number)
    if not outside:
        return
    lines = [
        f"{split_file}: {'line' if len(numbers) == 1 else 'lines'} {_line_ranges(numbers)}: folder {folder!r} "
        f"resolves to {resolved[folder]}"
        for (split_file, folder), numbers in outside.items()
    ]
    raise DataError(f"split entries must name folders inside the data root {resolved_root}, but " + "; ".join(lines))


def _lexical(path: Path) -> Path:
    return Path(os.path.normpath(os.path.abspath(path)))


def _line_ranges(numbers: Sequence[int]) -> str:
    """``[1, 2, 3, 7]`` -> ``"1-3, 7"``."""
    numbers = sorted(set(numbers))
    ranges = []
    start = previous = numbers[0]
    for n in numbers[1:] + [None]:
        if n is not None and n == previous + 1:
            previous = n
            continue
        ranges.append(f"{start}" if start == previous else f"{start}-{previous}")
        if n is not None:
            start = previous = n
    return ", ".join(ranges)


def check_files_exist(
    entries: Iterable[SplitEntry],
    required_files: Callable[[SplitEntry], Iterable[Path]],
    folder_of: Callable[[SplitEntry], Path],
    hint: str = "",
    exists: Callable[[Path], bool] = Path.is_file,
) -> None:
    """Raise one :class:`MissingFilesError` listing every missing file with its split-file line.

    Args:
        entries: split entries.
        required_files: the files one entry needs (images, context frames, ground truth).
        folder_of: the entry's drive / sequence folder; when the folder itself is missing it is reported once,
            with the lines that reference it, instead of file by file.
        hint: appended to the message (e.g. where the docs explain the layout).
        exists: file test; loaders pass a lookup in cached directory listings, which is much cheaper than one
            ``stat`` per file on a 22,600-line split.
    """
    missing: list[tuple[SplitEntry, Path]] = []
    missing_folders: dict[Path, list[int]] = {}
    lines: list[str] = []
    split_files = set()
    for entry in entries:
        split_files.add(entry.split_file)
        folder = folder_of(entry)
        if not folder.is_dir():
            missing_folders.setdefault(folder, []).append(entry.line_number)
            missing.append((entry, folder))
            continue
        for path in required_files(entry):
            if not exists(path):
                missing.append((entry, path))
                lines.append(f"  line {entry.line_number}: {path}")
    if not missing:
        return
    folder_lines = [f"  lines {_line_ranges(numbers)}: folder {folder}" for folder, numbers in missing_folders.items()]
    sources = ", ".join(str(p) for p in sorted(split_files))
    message = (
        f"{len(missing)} file(s) referenced by split {sources} are missing "
        f"({len(missing_folders)} missing folder(s), {len(lines)} missing file(s)):\n" + "\n".join(folder_lines + lines)
    )
    if hint:
        message += f"\n{hint}"
    raise MissingFilesError(message, missing)
