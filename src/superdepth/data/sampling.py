"""A sampler whose order is a pure function of (seed, epoch), sharded over DDP ranks, resumable mid-epoch.

Lightning restores the global step, the optimiser and the scheduler from a checkpoint, but a plain shuffled
DataLoader draws a new order after a resume. ``EpochSampler`` makes the epoch's order depend only on the seed
and the epoch number (which Lightning sets through ``set_epoch``), and ``skip(n)`` drops the first ``n``
indices of the next iteration, so a run resumed mid-epoch sees exactly the samples it had not seen yet, in
the same order. The DataModule records the position in its checkpoint state.

It also does the DDP sharding itself (the trainer configs set ``use_distributed_sampler: false``): Lightning's
``DistributedSamplerWrapper`` would shard after the skip and lose the position. Training shards are padded to
equal length (DDP needs the same number of steps on every rank); evaluation shards are not padded, so every
sample is scored exactly once and synced metrics equal a single-process run.
"""

from __future__ import annotations

from collections.abc import Iterator

import torch
import torch.distributed as dist
from torch.utils.data import Sampler

__all__ = ["EpochSampler"]


def _rank_and_world_size() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


class EpochSampler(Sampler[int]):
    """Indices ``0 .. length-1``, shuffled by ``(seed, epoch)`` or in order, this rank's shard.

    Args:
        length: dataset length.
        shuffle: a new permutation per epoch (training) or the natural order (evaluation).
        seed: base seed of the permutations; the same seed gives the same order on every run and rank.
        pad: pad the shards to equal length by repeating the first indices (training under DDP).
    """

    def __init__(self, length: int, shuffle: bool, seed: int = 0, pad: bool = True) -> None:
        if length <= 0:
            raise ValueError(f"EpochSampler needs a non-empty dataset, got length {length}")
        self.length = int(length)
        self.shuffle = bool(shuffle)
        self.seed = int(seed)
        self.pad = bool(pad)
        self.epoch = 0
        self._skip = 0

    def set_epoch(self, epoch: int) -> None:
        """Called by Lightning at the start of every epoch."""
        self.epoch = int(epoch)

    def skip(self, count: int) -> None:
        """Drop the first ``count`` indices of this rank's next iteration (a mid-epoch resume)."""
        if count < 0:
            raise ValueError(f"cannot skip a negative number of samples, got {count}")
        self._skip = int(count)

    def _order(self) -> torch.Tensor:
        if not self.shuffle:
            return torch.arange(self.length)
        generator = torch.Generator().manual_seed(self.seed + 1_000_003 * self.epoch)
        return torch.randperm(self.length, generator=generator)

    def _shard(self, order: torch.Tensor) -> torch.Tensor:
        rank, world_size = _rank_and_world_size()
        if world_size == 1:
            return order
        if self.pad and self.length % world_size:
            # Repeated whole where the dataset is smaller than the world: order[:extra] alone would leave the last
            # ranks short (3 samples over 8 ranks padded to 6), and a rank with fewer steps hangs the others.
            padded = -(-self.length // world_size) * world_size
            order = order.repeat(-(-padded // self.length))[:padded]
        return order[rank::world_size]

    def __iter__(self) -> Iterator[int]:
        shard = self._shard(self._order())
        skip, self._skip = self._skip, 0
        return iter(shard[skip:].tolist())

    def __len__(self) -> int:
        # The full shard: Lightning counts the batches of an epoch from it, also when resuming mid-epoch.
        rank, world_size = _rank_and_world_size()
        if world_size == 1:
            return self.length
        if self.pad:
            return -(-self.length // world_size)
        return len(range(rank, self.length, world_size))
