"""``trainer.precision=auto`` on the CPU: bf16 autocast where the processor computes in bf16, float32 elsewhere.

bf16 autocast only pays on a CPU with bf16 arithmetic in hardware (AMX tiles, or AVX-512 BF16). Without it oneDNN
converts every bf16 operand to float32 and back around float32 arithmetic, and the step gets slower, not faster.
Measured with ``experiment=quick`` (sub-pixel, 256x96, batch 8):

- 2026-12-13, a 2-core Xeon with bf16 in hardware: bf16 0.64 s per step, float32 1.64 s (bf16 2.6x faster);
- 2026-12-17, a 2-core Xeon with AVX-512 but neither AMX nor AVX-512 BF16, 20 steps each (the progress bar's
  rate): bf16 0.38 it/s, float32 1.02 it/s, so bf16 2.7x slower. A 3x3 convolution (128 -> 128 channels,
  4 x 96 x 256, channels_last) there ran at 66 GFLOP/s in bf16 against 268 in float32.

So ``trainer=cpu`` asks for ``auto`` and the training entry point replaces it with a concrete Lightning precision
before anything is built, so that the run's stored config, its ``metrics.json`` and its checkpoint name the
precision the run used. A concrete ``trainer.precision=...`` is never changed.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from superdepth.errors import ConfigError

__all__ = ["AUTO", "auto_cpu_precision", "cpu_has_native_bf16", "resolve_trainer_precision"]

log = logging.getLogger(__name__)

AUTO = "auto"

# torch.cpu.get_capabilities() keys of the instruction sets that compute bf16 products in hardware.
_NATIVE_BF16_CPU_FEATURES = ("amx_bf16", "avx512_bf16")


def cpu_has_native_bf16(capabilities: Mapping[str, Any] | None = None) -> bool:
    """Whether this CPU multiplies bf16 in hardware (AMX-BF16 or AVX-512 BF16).

    ``capabilities``: a ``torch.cpu.get_capabilities()`` mapping (default: this machine's)."""
    caps = torch.cpu.get_capabilities() if capabilities is None else capabilities
    return any(bool(caps.get(feature)) for feature in _NATIVE_BF16_CPU_FEATURES)


def auto_cpu_precision(capabilities: Mapping[str, Any] | None = None) -> tuple[str, str]:
    """The Lightning precision ``auto`` stands for on this CPU, and why, as ``(precision, reason)``.

    Only the CPU has a rule; the GPU trainer configs name their precision themselves."""
    if not cpu_has_native_bf16(capabilities):
        return "32-true", "this CPU has neither AMX-BF16 nor AVX-512 BF16, where bf16 autocast is slower than float32"
    return "bf16-mixed", "this CPU computes bf16 in hardware (AMX-BF16 or AVX-512 BF16)"


def _accelerator(trainer_cfg: DictConfig) -> str:
    accelerator = str(trainer_cfg.get("accelerator", "auto"))
    if accelerator == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return accelerator


def resolve_trainer_precision(cfg: DictConfig, capabilities: Mapping[str, Any] | None = None) -> str:
    """Replace ``trainer.precision=auto`` in ``cfg`` (in place) with the concrete precision; returns the precision.
    ``16-mixed`` on the CPU becomes ``bf16-mixed``, which is what Lightning runs there (with a warning only), so
    that the run's config and ``metrics.json`` record the precision it trained in.

    Raises :class:`superdepth.errors.ConfigError` for ``auto`` on an accelerator other than the CPU."""
    precision = OmegaConf.select(cfg, "trainer.precision")
    if str(precision) in ("16-mixed", "16") and _accelerator(cfg.trainer) == "cpu":
        log.warning(
            "trainer.precision=%s on the CPU: Lightning trains in bf16-mixed there (no float16 autocast on the CPU); "
            "recorded as bf16-mixed",
            precision,
        )
        cfg.trainer.precision = "bf16-mixed"
        return "bf16-mixed"
    if str(precision) != AUTO:
        return str(precision)
    accelerator = _accelerator(cfg.trainer)
    if accelerator != "cpu":
        raise ConfigError(
            f"trainer.precision=auto chooses only for the CPU, but trainer.accelerator={accelerator}: name the "
            "precision, e.g. trainer.precision=bf16-mixed (Ampere or newer) or 16-mixed (V100 and older)"
        )
    chosen, reason = auto_cpu_precision(capabilities)
    cfg.trainer.precision = chosen
    log.info("trainer.precision=auto: %s (%s)", chosen, reason)
    return chosen
