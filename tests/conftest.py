"""Shared test setup: deterministic seeds for every test, the tiny synthetic world, and the GPU marker.

Helpers that are not fixtures (hand-written KITTI trees, tiny training runs) live in the ``helpers`` package
(``tests/helpers``, importable from every test folder through ``pythonpath`` in ``pyproject.toml``).
"""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import pytest
import torch


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist (``make test``: one worker per core), each worker computes with its share of the cores,
    and so do the processes its tests start: small tensors gain little from intra-op threads, and workers that each
    took every core would only take turns."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0"))
    if workers > 1:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        threads = max(1, cores // workers)
        torch.set_num_threads(threads)
        os.environ.setdefault("OMP_NUM_THREADS", str(threads))


@pytest.fixture(autouse=True)
def _seed_everything() -> None:
    random.seed(0)
    np.random.seed(0)
    torch.manual_seed(0)


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory) -> Path:
    """The synthetic world at 160x48 with 3 drives of 4 frames (seed 0), rendered once per session.

    Read-only: a test that alters files renders a world of its own.
    """
    from superdepth.data.synthetic import ensure_world  # rendering imports the ray caster: only when asked for

    return ensure_world(
        tmp_path_factory.mktemp("tiny") / "world", drives=3, frames=4, width=160, height=48, progress=False
    )


@pytest.fixture(scope="session")
def one_step_checkpoint(tmp_path_factory) -> Path:
    """The ``last.ckpt`` of a one-step run of a slim model at 128x64 on a tiny world (``helpers.runs``), trained
    once per session for every test that only reads a real checkpoint. Read-only: a test that writes to it fails."""
    from helpers.runs import train_one_step  # trains with Lightning: only when a test asks for a checkpoint

    path = train_one_step(tmp_path_factory.mktemp("one_step"))
    path.chmod(0o444)
    return path


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Tests marked ``gpu`` need CUDA: skipped, with the reason, where there is none. Tests marked ``inductor``
    compile with torch.compile for minutes: they run when asked for (``make test-compile``: ``-m inductor``)."""
    inductor_asked = "inductor" in (config.getoption("-m") or "")
    skip_inductor = pytest.mark.skip(reason="compiles for minutes: run with `make test-compile` (pytest -m inductor)")
    skip_gpu = pytest.mark.skip(reason="needs a CUDA device (torch.cuda.is_available() is false)")
    for item in items:
        if "inductor" in item.keywords and not inductor_asked:
            item.add_marker(skip_inductor)
        if "gpu" in item.keywords and not torch.cuda.is_available():
            item.add_marker(skip_gpu)
