"""Activation checkpointing of DispNet's encoder and of its disparity branches: the same outputs and gradients,
fewer saved activations."""

from __future__ import annotations

import pytest
import torch
from torch.autograd.graph import saved_tensors_hooks

from superdepth.networks.dispnet import DispNet


def _outputs_and_grads(
    checkpoint_encoder: bool,
    checkpoint_disparity_branches: bool = False,
    upsampler: str = "subpixel",
    dtype: torch.dtype = torch.float64,
    bf16_autocast: bool = False,
) -> tuple[list[torch.Tensor], list[torch.Tensor], int]:
    torch.manual_seed(0)
    net = DispNet(
        disp_upsampler=upsampler,
        width_multiplier=0.25,
        checkpoint_encoder=checkpoint_encoder,
        checkpoint_disparity_branches=checkpoint_disparity_branches,
    ).to(dtype)
    image = torch.rand(2, 3, 64, 128, dtype=dtype)
    saved = []

    def pack(tensor: torch.Tensor) -> torch.Tensor:
        saved.append(tensor.numel())
        return tensor

    with saved_tensors_hooks(pack, lambda tensor: tensor), torch.autocast("cpu", torch.bfloat16, enabled=bf16_autocast):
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


@pytest.mark.parametrize("upsampler", ["subpixel", "resize_conv"])
def test_checkpointed_disparity_branches_give_the_same_outputs_and_gradients_and_keep_less(upsampler):
    plain_out, plain_grads, plain_saved = _outputs_and_grads(False, upsampler=upsampler)
    ckpt_out, ckpt_grads, ckpt_saved = _outputs_and_grads(False, True, upsampler=upsampler)
    for a, b in zip(plain_out, ckpt_out):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    for a, b in zip(plain_grads, ckpt_grads):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-15)
    # Sub-pixel branches keep four hidden maps per scale at the scale's resolution, the finest at the input's: the
    # largest activations of the net (about 60 % of what it saves here). Resize-conv branches, convolved at the
    # features' resolution in their phase form, keep little more than their input.
    assert ckpt_saved < (0.5 if upsampler == "subpixel" else 1.0) * plain_saved


def test_checkpointed_branches_replay_under_the_autocast_of_the_forward():
    # A replay outside bf16 autocast would compute float32 convolutions in the backward pass: other numbers than
    # the forward's, and a failed check of the saved tensors' dtypes.
    plain_out, plain_grads, _ = _outputs_and_grads(False, dtype=torch.float32, bf16_autocast=True)
    ckpt_out, ckpt_grads, _ = _outputs_and_grads(True, True, dtype=torch.float32, bf16_autocast=True)
    for a, b in zip(plain_out, ckpt_out):
        assert a.dtype == torch.float32  # the branches' sigmoid stays float32 under autocast
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    for a, b in zip(plain_grads, ckpt_grads):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("grad", [False, True])
def test_eval_and_no_grad_calls_do_not_checkpoint(grad):
    net = DispNet(width_multiplier=0.25, checkpoint_encoder=True, checkpoint_disparity_branches=True).eval()
    with torch.set_grad_enabled(grad):
        out = net(torch.rand(1, 3, 64, 64))
    assert out[0].shape == (1, 1, 64, 64)
