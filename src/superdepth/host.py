"""What machine a run or a benchmark ran on, in a few words: the figures of different machines differ by
several times (bf16 in hardware or not, core counts), so every measured figure carries its machine."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

__all__ = ["cpu_model", "host_summary"]


def cpu_model(cpuinfo: str | Path = "/proc/cpuinfo") -> str:
    """The processor's model name (Linux's ``/proc/cpuinfo``), else what :mod:`platform` knows."""
    try:
        for line in Path(cpuinfo).read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def host_summary() -> dict[str, Any]:
    """``{"cpu", "cores", "threads", "bf16_in_hardware", "cuda"}`` of this process's machine (``cuda``: the first
    GPU's name, ``None`` without one)."""
    # torch (~1.2 s) only when a summary is asked for: bench's --help and argument errors import this module too.
    import torch

    from superdepth.precision import cpu_has_native_bf16  # imports torch as well

    return {
        "cpu": cpu_model(),
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "threads": torch.get_num_threads(),
        "bf16_in_hardware": cpu_has_native_bf16(),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }
