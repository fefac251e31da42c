"""PoseNet: near-identity start with live features, output scales, proper rigid transforms, input contract."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from superdepth.geometry.pose import pose_vec_to_matrix
from superdepth.networks.posenet import PoseNet


def _frames(batch: int, num_context: int, height: int = 64, width: int = 128) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.rand(batch, 3, height, width), torch.rand(batch, num_context, 3, height, width)


def test_zero_initialised_head_gives_identity_transforms() -> None:
    net = PoseNet(num_context=2, head_init_std=0.0)
    target, context = _frames(3, 2)
    out = net(target, context)
    assert out.translation.shape == (3, 2, 3) and out.log_quat.shape == (3, 2, 3)
    assert out.transforms.shape == (3, 2, 4, 4)
    assert torch.equal(out.translation, torch.zeros(3, 2, 3))
    assert torch.equal(out.log_quat, torch.zeros(3, 2, 3))
    torch.testing.assert_close(out.transforms, torch.eye(4).expand(3, 2, 4, 4), atol=0, rtol=0)


def test_zero_initialised_head_still_learns() -> None:
    net = PoseNet(num_context=2, head_init_std=0.0)
    target, context = _frames(1, 2)
    net(target, context).translation.sum().backward()
    assert net.pose_head.bias.grad.abs().sum() > 0 and net.pose_head.weight.grad.abs().sum() > 0


def test_default_head_starts_near_identity_and_passes_a_gradient_to_the_encoder_at_once() -> None:
    torch.manual_seed(0)
    net = PoseNet(num_context=2)
    target, context = _frames(2, 2)
    out = net(target, context)
    assert 0 < out.translation.abs().max() < 0.1 and out.log_quat.abs().max() < 1e-3
    out.translation.sum().backward()
    first_conv = net.encoder[0]
    assert first_conv.weight.grad is not None and first_conv.weight.grad.abs().sum() > 0
    # An exactly zero head passes nothing back to the encoder on the first step.
    zero = PoseNet(num_context=2, head_init_std=0.0)
    zero(target, context).translation.sum().backward()
    assert zero.encoder[0].weight.grad is None or zero.encoder[0].weight.grad.abs().sum() == 0


def test_encoder_init_keeps_channels_alive_and_features_input_dependent() -> None:
    # PyTorch's default conv init (uniform weights and biases) leaves ~45-50 % of the last layer's channels dead
    # at step 0 on these inputs and pooled features that vary by ~3 % across them; He init with zero biases:
    # ~25-30 % dead, ~55 % variation (measured over 3 seeds).
    torch.manual_seed(0)
    net = PoseNet(num_context=2)
    generator = torch.Generator().manual_seed(1)
    # Smooth random "images" (upsampled noise), 8 different inputs.
    frames = torch.nn.functional.interpolate(
        torch.rand(8, 9, 8, 16, generator=generator), size=(64, 128), mode="bilinear", align_corners=False
    )
    with torch.no_grad():
        features = net.encoder((frames - net.input_mean) / net.input_std)
    dead = (features.amax(dim=(0, 2, 3)) <= 0).float().mean().item()
    pooled = features.mean(dim=(2, 3))
    variation = (pooled.std(dim=0).mean() / pooled.abs().mean()).item()
    assert dead < 0.4, dead
    assert variation > 0.2, variation
    for module in net.encoder:
        if isinstance(module, nn.Conv2d):
            assert torch.equal(module.bias, torch.zeros_like(module.bias))


@pytest.mark.parametrize("num_context", [1, 2, 4])
def test_random_outputs_are_proper_rigid_transforms(num_context: int) -> None:
    net = PoseNet(num_context=num_context, rotation_scale=1.0)
    nn.init.normal_(net.pose_head.weight, std=1.0)  # large rotations, up to and beyond 90 degrees
    nn.init.normal_(net.pose_head.bias, std=1.0)
    target, context = _frames(2, num_context, 32, 96)
    with torch.no_grad():
        out = net(target, context)
    assert out.log_quat.norm(dim=-1).max() > 0.3  # not a trivially small rotation
    rotation = out.transforms[..., :3, :3].double()
    eye = torch.eye(3, dtype=torch.float64).expand_as(rotation)
    torch.testing.assert_close(rotation @ rotation.transpose(-1, -2), eye, atol=1e-5, rtol=0)
    ones = torch.ones(2, num_context, dtype=torch.float64)
    torch.testing.assert_close(torch.linalg.det(rotation), ones, atol=1e-5, rtol=0)
    torch.testing.assert_close(out.transforms[..., 3, :], torch.tensor([0.0, 0, 0, 1]).expand(2, num_context, 4))
    torch.testing.assert_close(out.transforms[..., :3, 3], out.translation)
    torch.testing.assert_close(out.transforms, pose_vec_to_matrix(out.translation, out.log_quat))


def test_translation_and_rotation_scales_apply_to_their_own_outputs() -> None:
    net = PoseNet(num_context=2, translation_scale=1.0, rotation_scale=0.01)
    nn.init.normal_(net.pose_head.weight)
    target, context = _frames(1, 2)
    with torch.no_grad():
        reference = net(target, context)
        net.translation_scale, net.rotation_scale = 0.5, 1.0
        rescaled = net(target, context)
    torch.testing.assert_close(0.5 * reference.translation, rescaled.translation)
    torch.testing.assert_close(100 * reference.log_quat, rescaled.log_quat)
    with pytest.raises(ValueError, match="translation_scale"):
        PoseNet(translation_scale=0.0)
    with pytest.raises(ValueError, match="head_init_std"):
        PoseNet(head_init_std=-1.0)


def test_context_order_is_per_frame() -> None:
    # Each context frame gets its own 6 outputs: swapping the frames changes which row is which.
    net = PoseNet(num_context=2)
    nn.init.normal_(net.pose_head.weight)
    target, context = _frames(1, 2)
    with torch.no_grad():
        out = net(target, context)
    assert not torch.allclose(out.translation[:, 0], out.translation[:, 1])


def test_input_contract() -> None:
    net = PoseNet(num_context=2)
    target, context = _frames(1, 2)
    with pytest.raises(ValueError, match=r"context must have shape .*\(1, 2, 3, 64, 128\).*\(1, 3, 3, 64, 128\)"):
        net(target, torch.rand(1, 3, 3, 64, 128))
    with pytest.raises(ValueError, match=r"target must have shape"):
        net(target[:, :1], context)
    with pytest.raises(ValueError, match="num_context"):
        PoseNet(num_context=0)
