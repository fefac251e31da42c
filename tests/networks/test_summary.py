"""The cost summary: FLOP convention, meta-device counting, and the printed table."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from superdepth.networks.dispnet import DispNet
from superdepth.networks.posenet import PoseNet
from superdepth.networks.summary import count_parameters, dispnet_cost, forward_flops, main, summarise


def test_a_multiply_add_counts_as_two_flops() -> None:
    conv = nn.Conv2d(3, 8, 5, stride=2, padding=2)
    flops, _ = forward_flops(conv, torch.rand(1, 3, 32, 48))
    assert flops == 2 * 8 * 3 * 5 * 5 * 16 * 24


def test_meta_device_counts_equal_a_real_run() -> None:
    with torch.device("meta"):
        meta_net = DispNet(disp_upsampler="subpixel", width_multiplier=0.25)
        meta = dispnet_cost("m", meta_net, 128, 64, torch.device("meta"))
    real = dispnet_cost("r", DispNet(disp_upsampler="subpixel", width_multiplier=0.25), 128, 64, torch.device("cpu"))
    assert (meta.parameters, meta.flops, meta.branch_parameters, meta.branch_flops) == (
        real.parameters,
        real.flops,
        real.branch_parameters,
        real.branch_flops,
    )
    assert 0 < real.branch_flops < real.flops


def test_summary_rows_and_table(capsys: pytest.CaptureFixture[str]) -> None:
    rows = summarise(width=128, height=64)
    assert len(rows) == 6
    costs = {row.name.split(",")[1].split()[0]: row for row in rows[:4]}
    assert set(costs) == {"resize_conv", "deconv", "subpixel", "bilinear"}
    # The sub-pixel branches are the only ones with hidden layers: the most parameters and FLOPs.
    assert max(costs.values(), key=lambda r: r.branch_flops) is costs["subpixel"]
    assert costs["bilinear"].branch_parameters == 128 + 64 + 32 + 16 + 4  # four 1x1 projections
    assert rows[-1].parameters == count_parameters(PoseNet())
    main(["--width", "128", "--height", "64"])
    printed = capsys.readouterr().out
    assert printed.startswith("| model (128x64, batch 1) | params (M)")
    assert "subpixel" in printed and "multiply-add counted as 2 FLOPs" in printed
