"""CUDA smoke tests (marker ``gpu``: skipped without a CUDA device): the model's numbers on the GPU match the CPU's."""

from __future__ import annotations

import pytest
import torch

from superdepth.losses.objectives import StereoLoss
from superdepth.networks.dispnet import DispNet

pytestmark = pytest.mark.gpu


def test_dispnet_and_stereo_loss_on_cuda_match_the_cpu():
    net = DispNet(width_multiplier=0.25).eval()
    image = torch.rand(2, 3, 64, 128)
    source = torch.rand(2, 3, 64, 128)
    loss_fn = StereoLoss()
    cpu_loss, _ = loss_fn(net(image), image, source)
    gpu_net = net.to("cuda")
    gpu_loss, _ = loss_fn(gpu_net(image.cuda()), image.cuda(), source.cuda())
    assert torch.isfinite(gpu_loss)
    assert float(gpu_loss) == pytest.approx(float(cpu_loss), rel=1e-3)


def test_a_bf16_autocast_training_step_on_cuda_is_finite_and_moves_the_weights():
    net = DispNet(width_multiplier=0.25).cuda().to(memory_format=torch.channels_last)
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-4, fused=True)
    image = torch.rand(2, 3, 64, 128, device="cuda").contiguous(memory_format=torch.channels_last)
    source = torch.rand(2, 3, 64, 128, device="cuda")
    before = [p.detach().clone() for p in net.parameters()]
    with torch.autocast("cuda", dtype=torch.bfloat16):
        loss, _ = StereoLoss()(net(image), image, source)
    loss.backward()
    optimiser.step()
    assert torch.isfinite(loss)
    assert any(not torch.equal(a, b) for a, b in zip(before, net.parameters()))
