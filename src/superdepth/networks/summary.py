"""Parameter counts and forward FLOPs of the depth and pose networks, as a markdown table.

``python -m superdepth.networks.summary [--width 1024 --height 384]`` prints one row per disparity
up-sampler choice (full-resolution branches, the default), Godard's native-resolution pyramid, and the
pose network. FLOPs come from ``torch.utils.flop_counter.FlopCounterMode`` at batch 1, which counts a
multiply-add as 2 FLOPs and counts only convolutions and matrix products (not activations,
interpolation or pixel shuffle, which are a small share here). Models are built on the ``meta``
device by default, so the count needs no memory or compute; ``--device cpu`` runs it for real.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from superdepth.networks.dispnet import DispNet
from superdepth.networks.posenet import PoseNet
from superdepth.networks.upsamplers import UPSAMPLERS


@dataclass(frozen=True)
class ModelCost:
    """One table row. ``branch_*`` cover DispNet's disparity branches (0 for the pose network)."""

    name: str
    parameters: int
    flops: int
    branch_parameters: int
    branch_flops: int


def count_parameters(module: nn.Module) -> int:
    """Number of scalar parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


def forward_flops(module: nn.Module, *inputs: torch.Tensor) -> tuple[int, dict[str, int]]:
    """Total forward FLOPs (multiply-add = 2) of ``module(*inputs)`` and the FLOPs per submodule name."""
    counter = FlopCounterMode(display=False, depth=None)
    with torch.no_grad(), counter:
        module(*inputs)
    per_module = {name: sum(ops.values()) for name, ops in counter.get_flop_counts().items()}
    return counter.get_total_flops(), per_module


def dispnet_cost(name: str, net: DispNet, width: int, height: int, device: torch.device) -> ModelCost:
    image = torch.rand(1, 3, height, width, device=device)
    flops, per_module = forward_flops(net, image)
    root = type(net).__name__
    branch_flops = sum(per_module.get(f"{root}.disp_branches.{i}", 0) for i in range(len(net.disp_branches)))
    return ModelCost(name, count_parameters(net), flops, count_parameters(net.disp_branches), branch_flops)


def summarise(width: int = 1024, height: int = 384, device: str = "meta") -> list[ModelCost]:
    """Costs of DispNet for every disparity up-sampler, Godard's native pyramid, and PoseNet (3 frames)."""
    torch_device = torch.device(device)
    rows = []
    with torch_device:
        for upsampler in UPSAMPLERS:
            net = DispNet(disp_upsampler=upsampler).eval()
            rows.append(dispnet_cost(f"DispNet, {upsampler} branches (full res)", net, width, height, torch_device))
        native = DispNet(disp_upsampler="resize_conv", disp_resolution="native").eval()
        rows.append(dispnet_cost("DispNet, Godard 2017 (native-res pyramid)", native, width, height, torch_device))
        pose = PoseNet(num_context=2).eval()
        target = torch.rand(1, 3, height, width)
        context = torch.rand(1, 2, 3, height, width)
        pose_flops, _ = forward_flops(pose, target, context)
        rows.append(ModelCost("PoseNet (target + 2 context)", count_parameters(pose), pose_flops, 0, 0))
    return rows


def markdown_table(rows: Sequence[ModelCost], width: int, height: int) -> str:
    """The rows as a markdown table (parameters in millions, branch parameters in thousands, GFLOPs = FLOPs / 1e9)."""
    lines = [
        f"| model ({width}x{height}, batch 1) | params (M) | of which disp. branches (k) "
        "| GFLOPs | of which disp. branches |",
        "|---|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row.name} | {row.parameters / 1e6:.2f} | {row.branch_parameters / 1e3:.1f} | "
            f"{row.flops / 1e9:.1f} | {row.branch_flops / 1e9:.2f} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=1024)
    parser.add_argument("--height", type=int, default=384)
    parser.add_argument("--device", default="meta", help="meta (no compute, default), cpu or cuda")
    args = parser.parse_args(argv)
    rows = summarise(args.width, args.height, args.device)
    print(markdown_table(rows, args.width, args.height))
    print(
        "\nFLOPs: torch.utils.flop_counter.FlopCounterMode, a multiply-add counted as 2 FLOPs, convolutions "
        "and matrix products only. Flip augmentation runs DispNet twice (2x the FLOPs, same parameters)."
    )


if __name__ == "__main__":
    main()
