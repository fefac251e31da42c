"""Memo of decoded, resized training views (``data.view_cache_mb``), one per data-loading process.

Decoding a 640x192 PNG and resizing it takes about 5.8 ms on this project's 2-core CPU, so a pose-stage
triplet (target, partner and two context frames) costs 23 ms of decoding, 0.19 s of CPU per batch of 8:
more than PoseNet's forward, backward and Adam step at 256x96 (0.11 s) once the frozen depth net's disparity
is cached. Every frame is decoded again each epoch, and three times per epoch (as a target and as the context
of its two neighbours). This cache keeps each view as the 8-bit image the resize produced, so a hit gives the
same float32 tensor as a fresh decode, bit for bit (``image_to_tensor``'s ``uint8 / 255``).

It lives in the process that loads: with ``num_workers > 0`` each loader worker fills its own copy (so the
memory is up to ``num_workers`` times the budget, and it survives epochs only with persistent workers); a
pickled cache arrives empty in the worker, whatever its sender held.
"""

from __future__ import annotations

import logging
from collections.abc import Hashable

import torch

__all__ = ["ViewCache"]

log = logging.getLogger(__name__)


class ViewCache:
    """``(3, H, W)`` uint8 views by key, in host memory, up to ``budget_mb`` MiB (``2**20`` bytes) per process.

    Args:
        budget_mb: the most memory the cached views may take in one process, MiB; ``0`` disables the cache. Once
            full, new views are not stored (they are decoded each time they are drawn), nothing is evicted.
        key: the configuration key the budget comes from, named in errors.
    """

    def __init__(self, budget_mb: float = 0, key: str = "view_cache_mb") -> None:
        if isinstance(budget_mb, bool) or not isinstance(budget_mb, (int, float)) or not budget_mb >= 0:
            raise ValueError(f"{key} must be a number of MiB >= 0, got {budget_mb!r}")
        self.budget_mb = float(budget_mb)
        self.budget_bytes = int(self.budget_mb * 2**20)
        self._key = key
        self._entries: dict[Hashable, torch.Tensor] = {}
        self.used_bytes = 0
        self._full_logged = False

    @property
    def enabled(self) -> bool:
        return self.budget_bytes > 0

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, key: Hashable) -> torch.Tensor | None:
        """The cached uint8 view of ``key``, or ``None``."""
        return self._entries.get(key)

    def put(self, key: Hashable, view: torch.Tensor) -> bool:
        """Keep ``view`` ((3, H, W) uint8) under ``key`` if the budget allows; whether it is cached now."""
        if view.dtype != torch.uint8:
            raise TypeError(f"ViewCache holds 8-bit views, got {view.dtype}")
        if not self.enabled:
            return False
        if key in self._entries:
            return True
        size = view.numel()
        if self.used_bytes + size > self.budget_bytes:
            if not self._full_logged:
                self._full_logged = True
                log.info(
                    "%s: %.0f MiB hold %d views, the budget of this process; further views are decoded each time",
                    self._key,
                    self.budget_mb,
                    len(self._entries),
                )
            return False
        self._entries[key] = view.contiguous()
        self.used_bytes += size
        return True

    def __getstate__(self) -> dict:
        # Sent to a loader worker (or pickled anywhere): the budget travels, the views do not.
        return {"budget_mb": self.budget_mb, "key": self._key}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["budget_mb"], state["key"])
