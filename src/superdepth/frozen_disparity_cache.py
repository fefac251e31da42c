"""Memo of a frozen depth net's disparity per training sample, for the pose-only stage (``model.freeze_depth``).

With the depth net frozen, its disparity of a training sample is the same every epoch, yet recomputing it is
the larger part of a pose-only step: on the 2-core CPU at 256x96, batch 8, the DispNet forward takes 0.28 s
against 0.11 s for PoseNet's forward and backward with the multi-view loss and the Adam step (float32). The
cache keeps the finest disparity of each ``(dataset index, mirrored)`` pair from the first epoch on, in
float32 (bit-identical to a recomputation of the same input), up to a memory budget.

What the cached value is: the frozen net's disparity of the target image as the first epoch that drew the pair
delivered it, Godard's colour augmentation included (the augmentation runs on the device batch before the model
sees it). Later draws of the pair reuse it whatever their colour draw: the frozen net's disparity hardly moves
with a global gamma / brightness / colour change, and the pose net still sees the new colours.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = ["FrozenDisparityCache"]


class FrozenDisparityCache:
    """Finest disparity per ``(index, mirrored)`` key, in host memory, up to ``budget_mb`` megabytes.

    Args:
        budget_mb: the most memory the cached disparities may take, in MiB (``2**20`` bytes); ``0`` disables the
            cache. Once full, new keys are not stored (their batches are recomputed), nothing is evicted.
    """

    def __init__(self, budget_mb: float, key: str = "budget_mb") -> None:
        if isinstance(budget_mb, bool) or not isinstance(budget_mb, (int, float)) or not budget_mb >= 0:
            raise ValueError(f"{key} must be a number of MiB >= 0, got {budget_mb!r}")
        self.budget_bytes = int(float(budget_mb) * 2**20)
        self._entries: dict[tuple[int, bool], torch.Tensor] = {}
        self.used_bytes = 0

    @property
    def enabled(self) -> bool:
        return self.budget_bytes > 0

    def __len__(self) -> int:
        return len(self._entries)

    @staticmethod
    def keys(index: torch.Tensor, mirrored: torch.Tensor) -> list[tuple[int, bool]]:
        """``(B,)`` dataset indices and ``(B,)`` mirrored flags -> the batch's keys."""
        if index.shape != mirrored.shape or index.dim() != 1:
            raise ValueError(
                f"index and mirrored must both be (B,), got {tuple(index.shape)} and {tuple(mirrored.shape)}"
            )
        return list(zip((int(i) for i in index.tolist()), (bool(m) for m in mirrored.tolist())))

    def lookup(self, keys: Sequence[tuple[int, bool]]) -> list[torch.Tensor | None]:
        """The cached float32 disparity of each key (host memory), ``None`` where it is not cached."""
        return [self._entries.get(key) for key in keys] if self.enabled else [None] * len(keys)

    def store(self, keys: Sequence[tuple[int, bool]], disparity: torch.Tensor) -> None:
        """Keep ``disparity`` (B, ...) row by row under ``keys`` (B of them) while the budget allows."""
        if disparity.shape[0] != len(keys):
            raise ValueError(f"{len(keys)} keys for a batch of {disparity.shape[0]} disparities")
        for key, row in zip(keys, disparity.detach()):
            if key in self._entries:
                continue
            size = row.numel() * 4
            if self.used_bytes + size > self.budget_bytes:
                return
            self._entries[key] = row.to("cpu", torch.float32, copy=True)
            self.used_bytes += size

    def clear(self) -> None:
        self._entries.clear()
        self.used_bytes = 0
