"""glibc malloc settings for a training process on the CPU: big tensors from the heap, freed memory kept.

By default glibc serves an allocation above its mmap threshold (128 KiB, rising by itself to at most 32 MiB) with a
fresh ``mmap`` and returns it to the kernel when freed, and trims the heap's free top beyond 128 KiB. A training step
at 1024x384 allocates and frees gigabytes of image-sized tensors (19 MiB each for a batch of 4 float32 images), so
every step the kernel maps and zeroes them again on first touch: 412 000 minor page faults (1.6 GiB of pages) and
0.48 s of system time per batch-4 step, measured 2026-12-17 on the 2-core CPU (``resource.getrusage`` around two
steps of ``superdepth.bench.build_step``). With the mmap threshold at its 32 MiB maximum, trimming only beyond 2 GiB
and a 64 MiB top pad (:func:`tune_glibc_malloc`), the same steps took 33 000 faults and 0.07 s. Tensors above
32 MiB are still mapped per allocation (glibc's ceiling). The price: up to 2 GiB of freed memory stays with the
process instead of going back to the system between steps.

Linux with glibc only; elsewhere, and where ``mallopt`` refuses a value, nothing changes and the caller is told.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import sys
from collections.abc import Mapping
from typing import Any

from superdepth.errors import ConfigError

__all__ = ["HOST_MALLOC_KEYS", "tune_from_config", "tune_glibc_malloc"]

log = logging.getLogger(__name__)

# mallopt parameter numbers (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3
_MIB = 2**20
_INT_MAX = 2**31 - 1  # mallopt takes a C int

# The keys of the training config's ``host_malloc`` mapping: tune_glibc_malloc's keywords.
HOST_MALLOC_KEYS = ("mmap_threshold_mb", "trim_threshold_mb", "top_pad_mb")


def _libc() -> ctypes.CDLL | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None
    return libc if hasattr(libc, "mallopt") else None


def tune_glibc_malloc(mmap_threshold_mb: int = 32, trim_threshold_mb: int = 2047, top_pad_mb: int = 64) -> bool:
    """Set glibc's mmap threshold, trim threshold and top pad (MiB) for this process; True where all three took.

    ``mmap_threshold_mb`` above 32 is refused by glibc on 64-bit systems; each value must fit a C int in bytes
    (< 2048 MiB). Call it before the large allocations start (it applies to later ones). Forked data-loader
    workers inherit it.
    """
    values = {"mmap_threshold_mb": mmap_threshold_mb, "trim_threshold_mb": trim_threshold_mb, "top_pad_mb": top_pad_mb}
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value * _MIB <= _INT_MAX:
            raise ValueError(f"{key} must be an integer number of MiB in [0, 2047], got {value!r}")
    libc = _libc()
    if libc is None:
        log.info("not glibc on Linux: the allocator keeps its defaults")
        return False
    settings = (
        (_M_MMAP_THRESHOLD, mmap_threshold_mb),
        (_M_TRIM_THRESHOLD, trim_threshold_mb),
        (_M_TOP_PAD, top_pad_mb),
    )
    refused = [name for (param, mb), name in zip(settings, values) if libc.mallopt(param, mb * _MIB) != 1]
    if refused:
        log.warning("glibc's mallopt refused %s; the allocator keeps its defaults for those", ", ".join(refused))
    return not refused


def tune_from_config(settings: Any, key: str = "host_malloc") -> bool | None:
    """Apply a config's ``host_malloc`` value: null leaves the allocator alone (None), a mapping of
    :data:`HOST_MALLOC_KEYS` goes to :func:`tune_glibc_malloc` (its answer). Anything else, an unknown key or a
    value mallopt cannot take is a :class:`~superdepth.errors.ConfigError` that names ``key``."""
    if settings is None:
        return None
    if not isinstance(settings, Mapping):  # DictConfig is a Mapping
        raise ConfigError(f"{key}={settings!r}: must be null or a mapping of {list(HOST_MALLOC_KEYS)}")
    unknown = sorted(set(settings) - set(HOST_MALLOC_KEYS))
    if unknown:
        raise ConfigError(f"{key}: unknown key(s) {unknown}; expected {list(HOST_MALLOC_KEYS)}")
    try:
        return tune_glibc_malloc(**{name: settings[name] for name in settings})
    except ValueError as error:
        raise ConfigError(f"{key}: {error}") from None
