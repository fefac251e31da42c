"""``model.compile=true``: the depth net and the stereo loss through ``torch.compile`` (inductor), or eager with a
clear message where this machine cannot build inductor's kernels.

Inductor generates C++ kernels on CPU (it needs a C++ compiler: ``$CXX`` or ``g++``, as
``torch._inductor.config.cpp.cxx`` says) and Triton kernels on CUDA (it needs the ``triton`` package). Without
them the first compiled call would fail deep inside a training step with a compiler traceback; checking up front
lets the run go on uncompiled, which computes the same thing more slowly.

``nn.Module.compile`` compiles a module in place: its parameters, state-dict keys and checkpoints stay those of
the eager module, so a compiled run's checkpoint loads anywhere, compiled or not.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import shutil
from collections.abc import Iterable

from torch import nn

__all__ = ["compile_modules", "compiler_missing"]

log = logging.getLogger(__name__)


def compiler_missing(device_type: str) -> str | None:
    """Why inductor cannot build kernels for ``device_type`` (``"cpu"``, ``"cuda"``) on this machine; ``None``
    when it can."""
    if device_type == "cpu":
        compiler = os.environ.get("CXX") or "g++"
        if shutil.which(compiler) is None:
            return f"no C++ compiler: {compiler!r} is not on PATH (install g++ or set CXX to one)"
        return None
    if device_type == "cuda":
        if importlib.util.find_spec("triton") is None:
            return "the 'triton' package is not installed (it comes with the CUDA builds of torch)"
        return None
    return f"superdepth compiles for cpu and cuda only, not {device_type!r}"


def compile_modules(
    modules: Iterable[nn.Module],
    device_type: str,
    key: str = "model.compile",
    backend: str = "inductor",
    missing: str = "warn",
) -> bool:
    """Compile each module in place for ``device_type``; returns whether it did.

    Where no compiler is present, ``missing="warn"`` leaves the modules eager with a warning naming ``key``;
    ``"raise"`` raises a ``RuntimeError`` instead (a benchmark must not time eager modules as compiled ones).

    ``backend`` is torch.compile's; ``"aot_eager"`` (graph capture and AOT autograd without code generation, no
    compiler needed) is what the quick test uses.

    Compilation itself happens at each module's first call (the first training step takes the compile time:
    about a minute for DispNet with its loss on the 2-core CPU, docs/training.md); where no compiler is present
    the modules stay eager and a warning says why and what to do.
    """
    reason = compiler_missing(device_type) if backend == "inductor" else None
    if reason is not None:
        if missing == "raise":
            raise RuntimeError(f"{key}: {reason}")
        log.warning("%s=true: %s; everything runs eager (uncompiled: the same results, slower)", key, reason)
        return False
    for module in modules:
        module.compile(backend=backend)
    log.info("%s=true: depth net and loss compiled with torch.compile (%s) at their first call", key, backend)
    return True
