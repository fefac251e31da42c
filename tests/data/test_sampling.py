"""EpochSampler's DDP shards: equal lengths on every rank, every sample in some shard."""

from __future__ import annotations

import pytest

from superdepth.data import sampling
from superdepth.data.sampling import EpochSampler


@pytest.mark.parametrize("length, world_size", [(10, 4), (3, 8), (1, 2), (8, 8), (5, 1)])
def test_padded_training_shards_are_equal_and_cover_every_sample(monkeypatch, length, world_size):
    shards = []
    for rank in range(world_size):
        monkeypatch.setattr(sampling, "_rank_and_world_size", lambda rank=rank: (rank, world_size))
        sampler = EpochSampler(length, shuffle=True, seed=1, pad=True)
        shards.append(list(sampler))
    per_rank = -(-length // world_size)
    assert [len(shard) for shard in shards] == [per_rank] * world_size  # the same number of steps everywhere
    assert sorted(set(i for shard in shards for i in shard)) == list(range(length))
    # The padding repeats the start of the epoch's order, as for a dataset larger than the world.
    flat = [shards[i % world_size][i // world_size] for i in range(per_rank * world_size)]
    assert flat[length:] == (flat[:length] * world_size)[: per_rank * world_size - length]


def test_evaluation_shards_are_not_padded(monkeypatch):
    seen = []
    for rank in range(8):
        monkeypatch.setattr(sampling, "_rank_and_world_size", lambda rank=rank: (rank, 8))
        seen += list(EpochSampler(3, shuffle=False, pad=False))
    assert sorted(seen) == [0, 1, 2]
