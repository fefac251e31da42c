"""Networks: up-samplers, the DispNet depth network, flip augmentation and the pose network."""

from __future__ import annotations

from superdepth.networks.dispnet import DispNet, nearest_valid_size
from superdepth.networks.flip import FlipAugmentation, blend_flipped, flip_post_process
from superdepth.networks.posenet import PoseNet, PoseOutput
from superdepth.networks.upsamplers import (
    UPSAMPLERS,
    Bilinear,
    Deconv,
    ResizeConv,
    SubPixel,
    Upsampler,
    build_upsampler,
    upsampler_factory,
)

__all__ = [
    "UPSAMPLERS",
    "Bilinear",
    "Deconv",
    "DispNet",
    "FlipAugmentation",
    "PoseNet",
    "PoseOutput",
    "ResizeConv",
    "SubPixel",
    "Upsampler",
    "blend_flipped",
    "build_upsampler",
    "flip_post_process",
    "nearest_valid_size",
    "upsampler_factory",
]
