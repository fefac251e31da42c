"""PoseNet: identity at initialisation, proper rigid transforms, input contract."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from superdepth.geometry.pose import pose_vec_to_matrix
from superdepth.networks.posenet import PoseNet


def _frames(batch: int, num_context: int, height: int = 64, width: int = 128) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.rand(batch, 3, height, width), torch.rand(batch, num_context, 3, height, width)


def test_zero_initialised_head_gives_identity_transforms() -> None:
    net = PoseNet(num_context=2)
    target, context = _frames(3, 2)
    out = net(target, context)
    assert out.translation.shape == (3, 2, 3) and out.log_quat.shape == (3, 2, 3)
    assert out.transforms.shape == (3, 2, 4, 4)
    assert torch.equal(out.translation, torch.zeros(3, 2, 3))
    assert torch.equal(out.log_quat, torch.zeros(3, 2, 3))
    torch.testing.assert_close(out.transforms, torch.eye(4).expand(3, 2, 4, 4), atol=0, rtol=0)


def test_zero_initialised_head_still_learns() -> None:
    net = PoseNet(num_context=2)
    target, context = _frames(1, 2)
    net(target, context).translation.sum().backward()
    assert net.pose_head.bias.grad.abs().sum() > 0 and net.pose_head.weight.grad.abs().sum() > 0


@pytest.mark.parametrize("num_context", [1, 2, 4])
def test_random_outputs_are_proper_rigid_transforms(num_context: int) -> None:
    net = PoseNet(num_context=num_context, pose_scale=1.0)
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


def test_pose_scale_scales_the_raw_output() -> None:
    net = PoseNet(num_context=2, pose_scale=0.01)
    nn.init.normal_(net.pose_head.weight)
    target, context = _frames(1, 2)
    with torch.no_grad():
        small = net(target, context)
        net.pose_scale = 1.0
        large = net(target, context)
    torch.testing.assert_close(100 * small.translation, large.translation)
    torch.testing.assert_close(100 * small.log_quat, large.log_quat)


def test_context_order_is_per_frame() -> None:
    # Each context frame gets its own 6 outputs: swapping the frames changes which row is which.
    net = PoseNet(num_context=2, pose_scale=1.0)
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
