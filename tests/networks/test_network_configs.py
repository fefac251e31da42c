"""Hydra: conf/upsampler/*.yaml compose into factories that DispNet accepts; `upsampler=subpixel` swaps branches."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from omegaconf import OmegaConf
from torch import nn

from superdepth.networks.dispnet import DispNet
from superdepth.networks.upsamplers import UPSAMPLERS

from helpers import REPO_ROOT

CONF_DIR = REPO_ROOT / "conf"


def _compose_upsampler(name: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name=None, overrides=[f"+upsampler={name}"])


@pytest.mark.parametrize("name", sorted(UPSAMPLERS))
def test_each_config_instantiates_to_a_factory_of_its_class(name: str) -> None:
    cfg = _compose_upsampler(name)
    factory = instantiate(cfg.upsampler)
    module = factory(6, 2, 4)
    assert type(module) is UPSAMPLERS[name]
    assert module(torch.rand(1, 6, 3, 5)).shape == (1, 2, 12, 20)


def test_subpixel_config_carries_the_paper_hidden_channels() -> None:
    module = instantiate(_compose_upsampler("subpixel").upsampler)(16, 1, 8)
    assert module.hidden_channels == (32, 32, 32, 16) and module.icnr


@pytest.mark.parametrize(("name", "has_shuffle"), [("subpixel", True), ("resize_conv", False)])
def test_upsampler_override_swaps_the_disparity_branches(name: str, has_shuffle: bool) -> None:
    # How a model config composes it: the depth net's disp_upsampler interpolates the group's node.
    cfg = _compose_upsampler(name)
    model_cfg = OmegaConf.create(
        {
            "depth_net": {
                "_target_": "superdepth.networks.dispnet.DispNet",
                "disp_upsampler": "${upsampler}",
                "decoder_upsampler": {"_target_": "superdepth.networks.upsamplers.ResizeConv", "_partial_": True},
                "width_multiplier": 0.125,
            }
        }
    )
    OmegaConf.set_struct(cfg, False)  # composed configs are closed; a model group would add this key
    merged = OmegaConf.merge(cfg, model_cfg)
    net = instantiate(merged.depth_net)
    assert isinstance(net, DispNet)
    for branch in net.finest_first_branches:
        assert any(isinstance(m, nn.PixelShuffle) for m in branch.modules()) is has_shuffle
    assert not any(isinstance(m, nn.PixelShuffle) for m in net.decoder_upsamplers.modules())
