"""Pre-resized copies of the training images on disk (``data.resized_cache``), one folder per resolution.

At the paper's sizes every view of a sample decodes a full-size PNG (17 ms for a 1280x384 one on this project's
2-core CPU) only to shrink it; :mod:`superdepth.data.view_cache` keeps the result per loader process, in memory,
until the run ends. This cache keeps it on disk, for every run at that resolution: reading an entry takes 0.13 ms
at 640x192 (a re-encoded 640x192 PNG would take 3.5 ms to decode, 27 times as long, for a file 2.8 times smaller).

What is cached: the loaders resize the decoded image first, before anything else (there is no crop; flips and
colour augmentation come after the resize and are drawn anew for every sample), so the whole resized view is
cacheable. An entry holds exactly the ``(3, H, W)`` uint8 that ``read_rgb_image`` and
:func:`~superdepth.data.transforms.resize_to_uint8` make of the source, which the loaders turn into float32
(``uint8 / 255``) the same way in both cases: samples are bit-identical with and without the cache.

Layout: ``<cache_dir>/<data root's label>-<hash of its absolute path>/<W>x<H>/<source path under the root>.u8``.
An entry file is ``b"SDRESIZE"``, the header's length (uint32, little-endian), a UTF-8 JSON header padded with
spaces so that the pixels start at a multiple of 64 bytes, then the pixels, ``(3, H, W)`` uint8 in C order
(``np.memmap(path, np.uint8, "r", offset, (3, H, W))`` reads them). The header records the source (``source``: its
path relative to the data root; ``bytes`` and ``mtime_ns`` from its ``stat``; ``width`` and ``height`` as decoded),
the entry's ``size`` ``[W, H]``, the ``resize`` filter and Pillow version, and the pixels' ``crc32``.

Validity: an entry serves a source whose relative path, byte size and ``mtime_ns`` are the recorded ones, at the
recorded resize filter and Pillow version; anything else re-makes it. A file that is not a complete entry
(truncated, overwritten, bad checksum) is re-made with a warning naming it. Entries are written to a temporary
file beside them and moved into place with ``os.replace``, so concurrent loader workers and DDP ranks read either
the old complete file or the new one, never half of one.
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import os
import re
import secrets
import struct
import time
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import PIL
import torch
from PIL import Image
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from superdepth.data.kitti.frames import read_rgb_image
from superdepth.data.transforms import RESIZE_FILTER, resize_to_uint8
from superdepth.errors import ConfigError, DataError

__all__ = ["BuildReport", "ResizedImageCache", "read_entry_header"]

log = logging.getLogger(__name__)

MAGIC = b"SDRESIZE"
FORMAT_VERSION = 1
SUFFIX = ".u8"
_PREFIX = struct.Struct("<8sI")  # magic, header length
_ALIGN = 64
_MAX_HEADER = 1 << 16  # a real header is ~300 bytes; a larger length means the file is not an entry
_HEADER_TYPES = {
    "version": int,
    "source": str,
    "bytes": int,
    "mtime_ns": int,
    "width": int,
    "height": int,
    "size": list,
    "resize": str,
    "crc32": int,
}
_CHUNK = 4  # sources per build task: amortises the task's pickling, small enough to balance the processes


def _lexical(path: str | Path) -> Path:
    # Absolute and normalised without touching the disk: `..` collapsed, symlinks kept (those inside the data root
    # are its owner's, as for the split checks in superdepth.data.kitti.splits).
    return Path(os.path.normpath(os.path.abspath(Path(path).expanduser())))


def pipeline_tag() -> str:
    """The resize filter and the Pillow version an entry was made with (another version may round differently)."""
    return f"Pillow {PIL.__version__} {Image.Resampling(RESIZE_FILTER).name}"


def root_label(data_root: str | Path) -> str:
    """``<parent>_<name>-<10 hex digits of the absolute path's SHA-1>``: one folder per data root, readable."""
    root = _lexical(data_root)
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", "_".join(part for part in (root.parent.name, root.name) if part))
    return f"{name or 'root'}-{hashlib.sha1(str(root).encode()).hexdigest()[:10]}"


def _single_threaded() -> None:
    # A forked child of a process whose torch thread pool has run (a training run, not a fresh script) hangs in its
    # first parallel op (seen in image_to_uint8's copy); torch's DataLoader workers avoid it the same way.
    torch.set_num_threads(1)


class _NotAnEntry(Exception):
    """The file exists but is no complete entry (the reason is the message)."""


def _parse_header(prefix_and_header: bytes | memoryview, file_size: int) -> tuple[dict, int]:
    """The header dict and the pixels' offset, from a file's first bytes (the prefix and the header, or more)."""
    if len(prefix_and_header) < _PREFIX.size:
        raise _NotAnEntry(f"{file_size} bytes, shorter than an entry's header")
    magic, length = _PREFIX.unpack_from(prefix_and_header)
    if magic != MAGIC:
        raise _NotAnEntry("no SDRESIZE signature")
    if length > _MAX_HEADER or _PREFIX.size + length > len(prefix_and_header):
        raise _NotAnEntry(f"header of {length} bytes in a file of {file_size}")
    try:
        header = json.loads(bytes(prefix_and_header[_PREFIX.size : _PREFIX.size + length]).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as error:
        raise _NotAnEntry(f"unreadable header ({error})") from None
    if not isinstance(header, dict) or any(not isinstance(header.get(k), t) for k, t in _HEADER_TYPES.items()):
        raise _NotAnEntry(f"header lacks one of {sorted(_HEADER_TYPES)}")
    return header, _PREFIX.size + length


def _read_header(handle) -> tuple[dict, int, int]:
    """``(header, pixels' offset, file size)`` of an open entry, reading the header only (not 64 KiB per file
    when a build checks tens of thousands)."""
    size = os.fstat(handle.fileno()).st_size
    head = handle.read(_PREFIX.size)
    if len(head) == _PREFIX.size and _PREFIX.unpack(head)[1] <= _MAX_HEADER:
        head += handle.read(_PREFIX.unpack(head)[1])
    return *_parse_header(head, size), size


def read_entry_header(path: str | Path) -> dict:
    """The JSON header of an entry file (module docstring), e.g. to see what a cached image was made from.
    A file that is no entry raises ``DataError`` naming it."""
    with open(path, "rb") as handle:
        try:
            return _read_header(handle)[0]
        except _NotAnEntry as reason:
            raise DataError(f"{path}: not a resized-image cache entry ({reason})") from None


@dataclass(frozen=True)
class BuildReport:
    """What :meth:`ResizedImageCache.build` did: ``images`` asked for, ``made`` of them (re)made, in ``seconds``;
    ``bytes`` on disk for all ``images``."""

    images: int
    made: int
    seconds: float
    bytes: int


class _ImagesPerSecond(ProgressColumn):
    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:.1f} images/s" if speed else "", style="progress.data.speed")


class ResizedImageCache:
    """Views ``(3, height, width)`` uint8 of the images under ``data_root``, kept on disk (module docstring).

    Picklable (paths and numbers only), so each loader worker gets its own copy and reads the shared files.

    Args:
        cache_dir: the cache's folder (``data.resized_cache_dir``); this data root and resolution use
            ``cache_dir/<root label>/<width>x<height>`` (:attr:`folder`).
        data_root: the folder the sources' relative paths are taken from (the layout's root); sources outside it
            are refused.
        width, height: the training resolution, pixels.
    """

    def __init__(self, cache_dir: str | Path, data_root: str | Path, width: int, height: int) -> None:
        if not (isinstance(width, int) and isinstance(height, int)) or width <= 0 or height <= 0:
            raise ValueError(f"width and height must be positive integers, got {width!r} x {height!r}")
        self.data_root = _lexical(data_root)
        self.width, self.height = width, height
        self.folder = _lexical(cache_dir) / root_label(self.data_root) / f"{width}x{height}"
        self._tag = pipeline_tag()
        self._write_failed = False

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_write_failed"] = False  # each process warns once for itself
        return state

    @property
    def payload_bytes(self) -> int:
        """Bytes of one entry's pixels (the header adds at most a few hundred)."""
        return 3 * self.width * self.height

    def relative_source(self, source: str | Path) -> str:
        """``source``'s path under the data root, ``/``-separated; a ``DataError`` for one outside it."""
        path = _lexical(source)
        if not path.is_relative_to(self.data_root) or path == self.data_root:
            raise DataError(
                f"{source}: the resized-image cache keeps images under the data root {self.data_root} only "
                "(data.resized_cache)"
            )
        return path.relative_to(self.data_root).as_posix()

    def entry_path(self, source: str | Path) -> Path:
        """Where ``source``'s entry lives: its relative path under :attr:`folder`, plus ``.u8``."""
        entry = _lexical(self.folder / (self.relative_source(source) + SUFFIX))
        # relative_source has collapsed every `..` already (names come from split files, which are data); this is
        # the check that the result stays in the cache's folder whatever the name held.
        if not entry.is_relative_to(self.folder):
            raise DataError(f"{source}: its resized-cache entry {entry} would lie outside {self.folder}")
        return entry

    # Reading.
    def _check(self, header: dict, relative: str, stat: os.stat_result) -> bool:
        """Whether a well-formed entry's header matches the source as it is now (else it is stale)."""
        return (
            header["version"] == FORMAT_VERSION
            and header["source"] == relative
            and header["bytes"] == stat.st_size
            and header["mtime_ns"] == stat.st_mtime_ns
            and header["size"] == [self.width, self.height]
            and header["resize"] == self._tag
        )

    def _read(self, entry: Path, relative: str, stat: os.stat_result) -> tuple[torch.Tensor, tuple[int, int]] | None:
        """The entry's view and its source's decoded size; ``None`` if absent or stale; ``_NotAnEntry`` if broken."""
        try:
            with open(entry, "rb") as handle:
                size = os.fstat(handle.fileno()).st_size
                buffer = bytearray(size)
                read = handle.readinto(buffer)
        except FileNotFoundError:
            return None
        if read != size:
            raise _NotAnEntry(f"read {read} of {size} bytes")
        header, offset = _parse_header(memoryview(buffer), size)
        if not self._check(header, relative, stat):
            return None
        if size - offset != self.payload_bytes:
            raise _NotAnEntry(f"{size - offset} bytes of pixels, expected 3 x {self.width} x {self.height}")
        pixels = memoryview(buffer)[offset:]
        if zlib.crc32(pixels) != header["crc32"]:
            raise _NotAnEntry("the pixels' checksum does not match the header's")
        view = torch.frombuffer(buffer, dtype=torch.uint8, offset=offset, count=self.payload_bytes)
        return view.view(3, self.height, self.width), (header["width"], header["height"])

    def is_current(self, source: str | Path) -> bool:
        """Whether ``source`` has a complete entry made from it as it is now (header and file length checked;
        the checksum is checked when the entry is read)."""
        entry, relative = self.entry_path(source), self.relative_source(source)
        try:
            stat = os.stat(source)
            with open(entry, "rb") as handle:
                header, offset, size = _read_header(handle)
        except (OSError, _NotAnEntry):
            return False
        return self._check(header, relative, stat) and size - offset == self.payload_bytes

    # Making.
    def _make(self, source: Path, entry: Path, relative: str, lazy: bool) -> tuple[torch.Tensor, tuple[int, int]]:
        # The stat is taken before decoding: if the source changes meanwhile, the entry carries the older stamp and
        # is re-made at its next read, instead of passing old pixels off as the new file's.
        stat = os.stat(source)
        image = read_rgb_image(source)
        view = resize_to_uint8(image, self.width, self.height)
        header = {
            "version": FORMAT_VERSION,
            "source": relative,
            "bytes": stat.st_size,
            "mtime_ns": stat.st_mtime_ns,
            "width": image.width,
            "height": image.height,
            "size": [self.width, self.height],
            "resize": self._tag,
            "crc32": zlib.crc32(view.numpy().data),
        }
        text = json.dumps(header).encode("utf-8")
        text += b" " * (-(_PREFIX.size + len(text)) % _ALIGN)
        try:
            self._write_atomic(entry, _PREFIX.pack(MAGIC, len(text)) + text, view)
        except OSError as error:
            if not lazy:
                raise ConfigError(
                    f"data.resized_cache_dir: cannot write the resized-image cache entry {entry}: {error}"
                ) from None
            if not self._write_failed:
                # A full disk or a read-only cache must not stop training: the view is still good, only not kept.
                self._write_failed = True
                log.warning("resized-image cache: cannot write %s (%s); decoding such images each time", entry, error)
        return view, image.size

    @staticmethod
    def _write_atomic(entry: Path, head: bytes, view: torch.Tensor) -> None:
        entry.parent.mkdir(parents=True, exist_ok=True)
        temporary = entry.with_name(f".{entry.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
        try:
            with open(temporary, "wb") as handle:
                handle.write(head)
                handle.write(view.numpy().data)
            os.replace(temporary, entry)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise

    def load(self, source: str | Path) -> tuple[torch.Tensor, tuple[int, int]]:
        """``(3, height, width)`` uint8 view of ``source`` and its decoded ``(width, height)`` in pixels.

        From the entry where it is current; otherwise decoded, resized and written (a broken entry with a warning
        naming it). A missing or undecodable source raises as ``read_rgb_image`` does, naming the file.
        """
        source = Path(source)
        entry, relative = self.entry_path(source), self.relative_source(source)
        stat = os.stat(source)  # FileNotFoundError names the source
        try:
            found = self._read(entry, relative, stat)
        except _NotAnEntry as reason:
            log.warning(
                "resized-image cache: %s is no complete entry (%s); re-making it from %s", entry, reason, source
            )
            found = None
        except OSError as error:
            log.warning("resized-image cache: cannot read %s (%s); re-making it from %s", entry, error, source)
            found = None
        return found if found is not None else self._make(source, entry, relative, lazy=True)

    def _build_chunk(self, sources: Sequence[Path]) -> int:
        for source in sources:
            try:
                self._make(source, self.entry_path(source), self.relative_source(source), lazy=False)
            except OSError as error:
                message = str(error) if str(source) in str(error) else f"{source}: {error}"
                raise DataError(f"resized-image cache: {message}") from None
        return len(sources)

    def build(self, sources: Iterable[str | Path], *, workers: int = 1, progress: bool = True) -> BuildReport:
        """Make the entries of ``sources`` that are not current, with a progress bar (images, images/s).

        Args:
            sources: image files under the data root (duplicates are made once).
            workers: processes that decode and resize (the output does not depend on the count).
            progress: show the rich progress bar while building.

        Raises:
            DataError: a source is outside the data root, missing or undecodable (naming it).
            ConfigError: an entry cannot be written (naming it and ``data.resized_cache_dir``).
        """
        start = time.perf_counter()
        sources = sorted({Path(s) for s in sources})
        todo = [s for s in sources if not self.is_current(s)]
        if todo:
            chunks = [todo[i : i + _CHUNK] for i in range(0, len(todo), _CHUNK)]
            columns = (
                "[progress.description]{task.description}",
                BarColumn(),
                MofNCompleteColumn(),
                _ImagesPerSecond(),
            )
            with Progress(*columns, TimeElapsedColumn(), TimeRemainingColumn(), disable=not progress) as bar:
                task = bar.add_task(
                    f"resizing images to {self.width}x{self.height} into {self.folder}", total=len(todo)
                )
                if workers <= 1 or len(chunks) == 1:
                    for chunk in chunks:
                        bar.advance(task, self._build_chunk(chunk))
                else:
                    # fork where there is one: the children only decode and write files (no CUDA, no Lightning).
                    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
                    context = multiprocessing.get_context(method)
                    with context.Pool(min(workers, len(chunks)), initializer=_single_threaded) as pool:
                        for done in pool.imap_unordered(self._build_chunk, chunks):
                            bar.advance(task, done)
        seconds = time.perf_counter() - start
        report = BuildReport(len(sources), len(todo), seconds, self.disk_bytes(sources))
        log.info(
            "resized-image cache %s: %d images, %d made in %.1f s (%.1f images/s), %.1f MiB",
            self.folder,
            report.images,
            report.made,
            seconds,
            report.made / seconds if report.made and seconds > 0 else 0.0,
            report.bytes / 2**20,
        )
        return report

    def disk_bytes(self, sources: Iterable[str | Path]) -> int:
        """Bytes on disk of the entries of ``sources`` that exist."""
        total = 0
        for source in sources:
            try:
                total += os.stat(self.entry_path(source)).st_size
            except FileNotFoundError:
                pass
        return total
