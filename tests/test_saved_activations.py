"""saved_bytes_by_part: known answers on a two-layer net, and what encoder checkpointing gives back in DispNet."""

from __future__ import annotations

import torch
from torch import nn

from superdepth.networks.dispnet import DispNet
from superdepth.saved_activations import BETWEEN_PARTS, INPUTS, LOSS, PARAMETERS, saved_bytes_by_part


class _TwoLayers(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Conv2d(3, 4, 3, padding=1, bias=False)
        self.act = nn.Sequential(nn.ReLU())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.act(self.conv(x)))


def test_known_answer_per_part():
    net = _TwoLayers()
    image = torch.rand(2, 3, 8, 16)
    feature = 2 * 4 * 8 * 16 * 4  # one float32 (2, 4, 8, 16) map

    def loss_fn(out, target):
        return (out - target).square().mean()  # square saves its input, a new map

    parts = saved_bytes_by_part(net, loss_fn, (image,), (torch.rand(2, 4, 8, 16),))
    # conv saves its input (the image) and weight; ReLU (inside a Sequential) its output; the net's own sigmoid
    # its output; the loss the difference it squares. Nothing else.
    assert parts == {
        INPUTS: image.numel() * 4,
        "act": feature,
        BETWEEN_PARTS: feature,
        LOSS: feature,
        PARAMETERS: 4 * 3 * 3 * 3 * 4,
    }
    assert list(parts)[-1] in (INPUTS, PARAMETERS)  # sorted, largest first


def test_no_graph_is_left_and_the_hooks_are_removed():
    net = _TwoLayers()
    saved_bytes_by_part(net, lambda out: out.sum(), (torch.rand(1, 3, 8, 8),))
    assert all(not m._forward_pre_hooks and not m._forward_hooks for m in net.modules())
    assert saved_bytes_by_part(net, lambda out: out.sum(), (torch.rand(1, 3, 8, 8),)) == saved_bytes_by_part(
        net, lambda out: out.sum(), (torch.rand(1, 3, 8, 8),)
    )


def test_encoder_checkpointing_gives_back_the_encoders_bytes_only():
    torch.manual_seed(0)
    image = torch.rand(1, 3, 64, 128)

    def parts(checkpoint_encoder: bool) -> dict[str, int]:
        net = DispNet(width_multiplier=0.25, checkpoint_encoder=checkpoint_encoder).train()
        return saved_bytes_by_part(net, lambda disps: sum(d.mean() for d in disps), (image,))

    plain, checkpointed = parts(False), parts(True)
    # Inside the checkpoints nothing is kept; what each checkpoint keeps (its block's input) is saved where
    # DispNet.forward calls it, outside the encoder's modules.
    assert "encoder" in plain and "encoder" not in checkpointed
    kept_by_checkpoints = checkpointed[BETWEEN_PARTS] - plain.get(BETWEEN_PARTS, 0)
    assert 0 < kept_by_checkpoints < plain["encoder"]
    # The encoder's weights are saved inside the checkpoints too (not counted there); the decoder's stay.
    assert checkpointed[PARAMETERS] < plain[PARAMETERS]
    for part in ("decoder_convs", "disp_branches", "decoder_upsamplers"):
        assert checkpointed[part] == plain[part], part


def test_branch_checkpointing_gives_back_the_disparity_branches_bytes():
    torch.manual_seed(0)
    image = torch.rand(1, 3, 64, 128)

    def parts(checkpoint_disparity_branches: bool) -> dict[str, int]:
        net = DispNet(
            disp_upsampler="subpixel",
            width_multiplier=0.25,
            checkpoint_disparity_branches=checkpoint_disparity_branches,
        ).train()
        return saved_bytes_by_part(net, lambda disps: sum(d.mean() for d in disps), (image,))

    plain, checkpointed = parts(False), parts(True)
    # The checkpoint keeps the branch's input, the decoder level's output, which that level keeps anyway (for the
    # next level's up-sampler): each storage is counted once, so nothing new is kept between the parts.
    assert plain["disp_branches"] > 0 and "disp_branches" not in checkpointed
    assert checkpointed.get(BETWEEN_PARTS, 0) == plain.get(BETWEEN_PARTS, 0)
    for part in ("decoder_convs", "encoder", "decoder_upsamplers"):
        assert checkpointed[part] == plain[part], part
