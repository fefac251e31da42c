"""model.compile: the compiled training step computes the eager one's loss and gradients; where no compiler is
present the run stays eager and says why."""

from __future__ import annotations

import logging

import pytest
import torch

from superdepth import compilation
from superdepth.losses.objectives import StereoLoss
from superdepth.networks.dispnet import DispNet


def test_a_missing_cpu_compiler_is_named_and_the_modules_stay_eager(monkeypatch, caplog):
    monkeypatch.setenv("CXX", "no-such-compiler-xyz")
    assert "no-such-compiler-xyz" in compilation.compiler_missing("cpu")
    net = DispNet(width_multiplier=0.25)
    with caplog.at_level(logging.WARNING, logger="superdepth.compilation"):
        assert compilation.compile_modules([net], "cpu") is False
    assert "model.compile=true: no C++ compiler" in caplog.text and "runs eager" in caplog.text
    assert net._compiled_call_impl is None  # nn.Module.compile was not called


def test_other_devices_are_refused_by_name():
    assert "mps" in compilation.compiler_missing("mps")


def _train_step(backend: str | None) -> tuple[torch.Tensor, list[torch.Tensor], list[torch.Tensor]]:
    """Loss and gradients of one bf16 channels_last train step, eager, then (with ``backend``) compiled."""
    torch.manual_seed(0)
    # One scale: the compile time grows with the graph (each scale adds a branch and a loss), not with the width.
    net = DispNet(disp_upsampler="subpixel", width_multiplier=0.25, num_scales=1)
    net = net.to(memory_format=torch.channels_last)
    loss_fn = StereoLoss()
    image = torch.rand(2, 3, 64, 128).contiguous(memory_format=torch.channels_last)
    source = torch.rand(2, 3, 64, 128)

    def step() -> tuple[torch.Tensor, list[torch.Tensor]]:
        net.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            loss, _ = loss_fn(net(image), image, source)
        loss.backward()
        return loss.detach(), [p.grad.clone() for p in net.parameters()]

    eager_loss, eager_grads = step()
    keys = list(net.state_dict())
    assert compilation.compile_modules([net, loss_fn], "cpu", backend=backend) is True
    compiled_loss, compiled_grads = step()
    assert list(net.state_dict()) == keys  # in place: checkpoints keep the eager module's keys
    assert net._compiled_call_impl is not None and loss_fn._compiled_call_impl is not None
    return torch.stack([eager_loss, compiled_loss]), eager_grads, compiled_grads


def test_the_captured_train_step_computes_the_eager_one_exactly():
    # aot_eager: dynamo's graph capture and AOT autograd's backward, running the eager kernels (no code generation,
    # seconds): the captured step must be the same computation, to the bit.
    losses, eager_grads, compiled_grads = _train_step("aot_eager")
    assert losses[0] == losses[1]
    for eager, compiled in zip(eager_grads, compiled_grads):
        torch.testing.assert_close(compiled, eager, rtol=0, atol=0)


@pytest.mark.inductor
@pytest.mark.skipif(compilation.compiler_missing("cpu") is not None, reason="no C++ compiler for inductor")
def test_the_inductor_compiled_bf16_train_step_matches_the_eager_one():
    # Inductor fuses kernels and rounds bf16 in other places: agreement to bf16 tolerance. Compiling takes minutes
    # on a cold cache (313 s on the 2-core CPU under load), so this runs with `make test-compile`, not in CI.
    losses, eager_grads, compiled_grads = _train_step("inductor")
    torch.testing.assert_close(losses[1], losses[0], rtol=2e-3, atol=0)
    for eager, compiled in zip(eager_grads, compiled_grads):
        assert float((compiled - eager).norm() / eager.norm()) < 0.05


def test_model_compile_true_compiles_the_depth_net_and_loss_of_a_training_run(tmp_path, monkeypatch):
    from superdepth import system
    from superdepth.checkpoint import load_module

    from helpers.runs import ONE_STEP, _train, tiny_world_overrides

    compiled = []

    def compile_quickly(modules, device_type, key="model.compile", backend="inductor"):
        modules = list(modules)
        compiled.extend(type(m).__name__ for m in modules)
        return compilation.compile_modules(modules, device_type, key, backend="aot_eager")

    monkeypatch.setattr(system, "compile_modules", compile_quickly)
    checkpoint = _train(tmp_path, [*tiny_world_overrides(tmp_path / "world"), *ONE_STEP, "model.compile=true"])
    assert compiled == ["FlipAugmentation", "StereoLoss"]
    module, _ = load_module(checkpoint)  # a compiled run's checkpoint loads as a plain module
    assert module.compile_requested and not module.compiled
