"""trainer.precision=auto: the CPU rule, the in-place resolution, and what it leaves alone."""

from __future__ import annotations

import pytest
import torch

from superdepth.errors import ConfigError
from superdepth.precision import auto_cpu_precision, cpu_has_native_bf16, resolve_trainer_precision

from helpers.runs import compose_train

NO_BF16 = {"avx2": True, "avx512_f": True, "avx512_vnni": True, "amx_bf16": False, "avx512_bf16": False}


@pytest.mark.parametrize(
    ("capabilities", "native"),
    [
        (NO_BF16, False),
        ({**NO_BF16, "amx_bf16": True}, True),
        ({**NO_BF16, "avx512_bf16": True}, True),
        ({}, False),
    ],
    ids=["avx512-only", "amx", "avx512-bf16", "unknown"],
)
def test_native_bf16_is_amx_or_avx512_bf16(capabilities, native):
    assert cpu_has_native_bf16(capabilities) is native
    assert auto_cpu_precision(capabilities)[0] == ("bf16-mixed" if native else "32-true")


def test_this_machine_is_read_from_torch():
    caps = torch.cpu.get_capabilities()
    assert cpu_has_native_bf16() is bool(caps.get("amx_bf16") or caps.get("avx512_bf16"))


def test_the_cpu_trainer_asks_for_auto_and_gets_a_lightning_precision():
    cfg = compose_train(["trainer=cpu"])
    assert cfg.trainer.precision == "auto"
    assert resolve_trainer_precision(cfg, NO_BF16) == "32-true" and cfg.trainer.precision == "32-true"
    cfg = compose_train(["trainer=cpu"])
    assert resolve_trainer_precision(cfg, {"amx_bf16": True}) == "bf16-mixed"
    assert cfg.trainer.precision == "bf16-mixed"


@pytest.mark.parametrize("asked", ["bf16-mixed", "32-true"])
def test_a_named_precision_is_never_changed(asked):
    cfg = compose_train(["trainer=cpu", f"trainer.precision={asked}"])
    assert resolve_trainer_precision(cfg, NO_BF16) == asked and cfg.trainer.precision == asked
    cfg = compose_train(["trainer=gpu", f"trainer.precision={asked}"])
    assert resolve_trainer_precision(cfg, NO_BF16) == asked and cfg.trainer.precision == asked


def test_float16_on_the_cpu_is_recorded_as_the_bfloat16_that_lightning_runs(caplog):
    # Lightning swaps 16-mixed for bf16-mixed on the CPU with a warning; the stored config said 16-mixed.
    cfg = compose_train(["trainer=ddp_8xv100", "trainer.accelerator=cpu", "trainer.devices=2"])
    assert cfg.trainer.precision == "16-mixed"
    assert resolve_trainer_precision(cfg, NO_BF16) == "bf16-mixed" and cfg.trainer.precision == "bf16-mixed"
    assert "trains in bf16-mixed there" in caplog.text
    cfg = compose_train(["trainer=ddp_8xv100"])  # the V100s: float16 it is
    assert resolve_trainer_precision(cfg, NO_BF16) == "16-mixed" and cfg.trainer.precision == "16-mixed"


def test_auto_on_a_gpu_trainer_is_refused_naming_the_key():
    cfg = compose_train(["trainer=gpu", "trainer.precision=auto"])
    with pytest.raises(ConfigError, match=r"trainer\.precision=auto.*trainer\.accelerator=gpu"):
        resolve_trainer_precision(cfg, NO_BF16)
