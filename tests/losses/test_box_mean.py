"""SSIM's 3x3 box mean: its backward pass is the adjoint of the forward sums (a custom autograd Function), with
the values of autograd's own backward through the shifted slices."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch.utils._python_dispatch import TorchDispatchMode

from superdepth.losses.photometric import _local_mean


def _reference(image):
    padded = F.pad(image, (1, 1, 1, 1), mode="reflect")
    rows = padded[..., :-2, :] + padded[..., 1:-1, :] + padded[..., 2:, :]
    return (rows[..., :-2] + rows[..., 1:-1] + rows[..., 2:]) / 9.0


@pytest.mark.parametrize("size", [(2, 2), (2, 5), (5, 7), (4, 6)])
def test_the_box_mean_and_its_gradient_are_the_slices(size):
    image = torch.rand(2, 3, *size, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(_local_mean, (image,))
    weights = torch.rand(2, 3, *size, dtype=torch.float64)
    assert torch.equal(_local_mean(image), _reference(image))  # the same ops forward: bit for bit
    (got,) = torch.autograd.grad((_local_mean(image) * weights).sum(), image)
    (want,) = torch.autograd.grad((_reference(image) * weights).sum(), image)
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-14)


def test_the_gradient_of_a_channels_last_float32_map_matches():
    image = torch.rand(2, 3, 12, 20).contiguous(memory_format=torch.channels_last).requires_grad_(True)
    weights = torch.rand(2, 3, 12, 20)
    (got,) = torch.autograd.grad((_local_mean(image) * weights).sum(), image)
    (want,) = torch.autograd.grad((_reference(image) * weights).sum(), image)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)


class _Ops(TorchDispatchMode):
    def __init__(self):
        super().__init__()
        self.names = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.names.append(str(func.overloadpacket))
        return func(*args, **(kwargs or {}))


def test_the_backward_pass_is_the_adjoint_without_zero_filled_or_padded_copies():
    image = torch.rand(1, 3, 16, 16, requires_grad=True)
    out = _local_mean(image)
    with _Ops() as ops:
        out.backward(torch.ones_like(out))
    # No per-slice zero-filled gradient, and no padded copy either: two copies and in-place sums.
    assert not {"aten.slice_backward", "aten.fill_", "aten.constant_pad_nd", "aten.zeros"} & set(ops.names), ops.names
    assert ops.names.count("aten.clone") == 2, ops.names
