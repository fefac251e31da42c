"""Data: KITTI raw / odometry loaders (``kitti``), the synthetic world (``synthetic``), sample transforms and the
Lightning DataModule (``datamodule``; see its docstring for the batch keys)."""

from __future__ import annotations

from typing import Any

__all__ = ["KittiDataModule", "collate_samples"]


def __getattr__(name: str) -> Any:
    # Lazy, so that importing superdepth.data.synthetic or .kitti does not pull in Lightning.
    if name in __all__:
        from superdepth.data import datamodule  # lazy: datamodule imports Lightning

        return getattr(datamodule, name)
    raise AttributeError(f"module 'superdepth.data' has no attribute {name!r}")
