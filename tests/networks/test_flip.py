"""Flip augmentation: the blend formula, exact symmetry, and gradients through both passes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from superdepth.networks.dispnet import DispNet
from superdepth.networks.flip import FlipAugmentation, blend_flipped, border_ramps, flip_post_process


def _reference_blend(d: np.ndarray, d_f: np.ndarray) -> np.ndarray:
    # Godard et al., CVPR 2017, section 4.3, written out independently in float64.
    x = np.linspace(0.0, 1.0, d.shape[-1])
    m_l = 1.0 - np.clip(20.0 * (x - 0.05), 0.0, 1.0)
    m_r = 1.0 - np.clip(20.0 * ((1.0 - x) - 0.05), 0.0, 1.0)
    return m_r * d + m_l * d_f + (1.0 - m_l - m_r) * 0.5 * (d + d_f)


@pytest.mark.parametrize("width", [1, 7, 37, 128, 1242])
def test_blend_matches_the_formula(width: int) -> None:
    d, d_f = torch.rand(2, 1, 5, width), torch.rand(2, 1, 5, width)
    expected = torch.from_numpy(_reference_blend(d.double().numpy(), d_f.double().numpy())).float()
    torch.testing.assert_close(blend_flipped(d, d_f), expected, atol=1e-6, rtol=1e-6)


def test_border_ramps() -> None:
    m_l, m_r = border_ramps(201)
    x = torch.linspace(0, 1, 201)
    assert torch.all(m_l[x <= 0.05] == 1) and torch.all(m_l[x >= 0.1] == 0)
    assert torch.equal(m_r, m_l.flip(0))
    # The left border comes from the flipped prediction, the right one from the direct one.
    d, d_f = torch.zeros(1, 1, 1, 201), torch.ones(1, 1, 1, 201)
    blended = blend_flipped(d, d_f)[0, 0, 0]
    assert blended[0] == 1 and blended[-1] == 0 and blended[100] == 0.5


def test_blend_of_identical_maps_is_the_map_bit_for_bit() -> None:
    d = torch.rand(3, 1, 8, 50)
    assert torch.equal(blend_flipped(d, d.clone()), d)


def test_blend_is_differentiable_in_both_inputs() -> None:
    d = torch.rand(1, 1, 3, 25, dtype=torch.float64, requires_grad=True)
    d_f = torch.rand(1, 1, 3, 25, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(blend_flipped, (d, d_f))


def test_blend_rejects_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match=r"same shape.*\(1, 1, 4, 8\).*\(1, 1, 4, 9\)"):
        blend_flipped(torch.rand(1, 1, 4, 8), torch.rand(1, 1, 4, 9))


class ChannelMean(nn.Module):
    """Flip-equivariant bit for bit: a per-pixel function, at two scales (the second drops rows only,
    since a pooling window sums its pixels in a different order once mirrored)."""

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        gray = image.mean(dim=1, keepdim=True)
        return [gray, gray[..., ::2, :]]


class Symmetrised(nn.Module):
    """``g(x) + flip(g(flip(x)))``: flip-equivariant for any ``g``, here a random tiny DispNet."""

    def __init__(self, inner: nn.Module) -> None:
        super().__init__()
        self.inner = inner

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        direct, mirrored = self.inner(image), self.inner(image.flip(-1))
        return [a + b.flip(-1) for a, b in zip(direct, mirrored)]


def _tiny_dispnet() -> DispNet:
    return DispNet(disp_upsampler="subpixel", width_multiplier=0.125)


def test_equivariant_network_is_unchanged_by_flip_augmentation() -> None:
    image = torch.rand(2, 3, 64, 128)
    net = ChannelMean()
    for fused, plain in zip(FlipAugmentation(net)(image), net(image)):
        assert torch.equal(fused, plain)
    symmetric = Symmetrised(_tiny_dispnet())
    with torch.no_grad():
        for fused, plain in zip(FlipAugmentation(symmetric)(image), symmetric(image)):
            torch.testing.assert_close(fused, plain, atol=1e-6, rtol=1e-6)


def test_fused_output_is_flip_equivariant_for_any_network() -> None:
    net = FlipAugmentation(_tiny_dispnet())
    image = torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        for a, b in zip(net(image.flip(-1)), net(image)):
            torch.testing.assert_close(a, b.flip(-1), atol=1e-6, rtol=1e-6)


def test_disabled_is_the_plain_network() -> None:
    net = _tiny_dispnet()
    image = torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        for a, b in zip(FlipAugmentation(net, enabled=False)(image), net(image)):
            assert torch.equal(a, b)


def _parameter_grads(net: nn.Module, loss: torch.Tensor) -> torch.Tensor:
    grads = torch.autograd.grad(loss, list(net.parameters()), allow_unused=True, retain_graph=True)
    return torch.cat([(g if g is not None else torch.zeros_like(p)).flatten() for g, p in zip(grads, net.parameters())])


def test_gradients_reach_the_network_through_both_passes() -> None:
    net = _tiny_dispnet()
    wrapped = FlipAugmentation(net)
    image = torch.rand(1, 3, 64, 128)
    border = 4  # columns where m_l = 1 (left) or m_r = 1 (right): 4 / 127 < 5 %
    fused = wrapped(image)[0]
    left = _parameter_grads(net, fused[..., :border].sum())
    right = _parameter_grads(net, wrapped(image)[0][..., -border:].sum())
    # The left border is the flipped pass alone, the right border the direct pass alone.
    flipped_back = net(image.flip(-1))[0].flip(-1)
    direct = net(image)[0]
    expected_left = _parameter_grads(net, flipped_back[..., :border].sum())
    expected_right = _parameter_grads(net, direct[..., -border:].sum())
    assert left.abs().sum() > 0 and right.abs().sum() > 0
    torch.testing.assert_close(left, expected_left, atol=1e-6, rtol=1e-4)
    torch.testing.assert_close(right, expected_right, atol=1e-6, rtol=1e-4)
    # In the middle both passes contribute half each.
    middle = slice(40, 88)
    mixed = _parameter_grads(net, wrapped(image)[0][..., middle].sum())
    halves = 0.5 * (
        _parameter_grads(net, direct[..., middle].sum()) + _parameter_grads(net, flipped_back[..., middle].sum())
    )
    torch.testing.assert_close(mixed, halves, atol=1e-6, rtol=1e-4)


def test_post_process_is_the_same_blend_without_gradients() -> None:
    net = _tiny_dispnet()
    image = torch.rand(1, 3, 64, 128)
    processed = flip_post_process(net, image)
    from_disabled_wrapper = FlipAugmentation(net, enabled=False).post_process(image)
    assert not any(p.requires_grad for p in processed + from_disabled_wrapper)
    for a, b, c in zip(processed, from_disabled_wrapper, FlipAugmentation(net)(image)):
        torch.testing.assert_close(a, c.detach())
        torch.testing.assert_close(b, c.detach())


def test_network_returning_a_tensor_keeps_its_output_type() -> None:
    fused = FlipAugmentation(nn.Identity())(torch.rand(1, 3, 4, 8))
    assert isinstance(fused, torch.Tensor) and fused.shape == (1, 3, 4, 8)
    with pytest.raises(TypeError, match="depth_net must be an nn.Module"):
        FlipAugmentation(lambda x: x)  # type: ignore[arg-type]
