"""Activation checkpointing of DispNet's encoder: the same outputs and gradients, fewer saved activations."""

from __future__ import annotations

import pytest
import torch
from torch.autograd.graph import saved_tensors_hooks

from superdepth.networks.dispnet import DispNet


def _outputs_and_grads(checkpoint_encoder: bool) -> tuple[list[torch.Tensor], list[torch.Tensor], int]:
    torch.manual_seed(0)
    net = DispNet(disp_upsampler="subpixel", width_multiplier=0.25, checkpoint_encoder=checkpoint_encoder).double()
    image = torch.rand(2, 3, 64, 128, dtype=torch.float64)
    saved = []

    def pack(tensor: torch.Tensor) -> torch.Tensor:
        saved.append(tensor.numel())
        return tensor

    with saved_tensors_hooks(pack, lambda tensor: tensor):
        disparities = net(image)
    sum(d.square().mean() for d in disparities).backward()
    return [d.detach() for d in disparities], [p.grad for p in net.parameters()], sum(saved)


def test_checkpointed_encoder_gives_the_same_outputs_and_gradients_with_fewer_saved_elements():
    plain_out, plain_grads, plain_saved = _outputs_and_grads(False)
    ckpt_out, ckpt_grads, ckpt_saved = _outputs_and_grads(True)
    for a, b in zip(plain_out, ckpt_out):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    for a, b in zip(plain_grads, ckpt_grads):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-15)
    # Each block's inner activation (about half of what the encoder saves) is recomputed, not kept.
    assert ckpt_saved < 0.9 * plain_saved


@pytest.mark.parametrize("grad", [False, True])
def test_eval_and_no_grad_calls_do_not_checkpoint(grad):
    net = DispNet(width_multiplier=0.25, checkpoint_encoder=True).eval()
    with torch.set_grad_enabled(grad):
        out = net(torch.rand(1, 3, 64, 64))
    assert out[0].shape == (1, 1, 64, 64)
