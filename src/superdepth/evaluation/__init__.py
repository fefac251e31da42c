"""The two evaluation tasks behind ``superdepth-eval``: depth on the Eigen protocol (:mod:`.depth`) and odometry on
the KITTI devkit's protocol (:mod:`.odometry`, with :mod:`.odometry_scores`, :mod:`.constant_velocity` and
:mod:`.odometry_report`); :mod:`.prediction_files` reads other methods' depth maps, :mod:`.common` holds what the
tasks share."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["evaluate_depth", "evaluate_odometry"]

# name -> the submodule that defines it. Imported on first use (PEP 562): the tasks import torch (~3 s), which
# the light submodules (odometry_scores, odometry_report, the table drivers' formatting) must not pay for.
_LAZY = {"evaluate_depth": "depth", "evaluate_odometry": "odometry"}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    # A fixed submodule name from _LAZY above.
    return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
