"""Pose network: SfMLearner's (Zhou et al. 2017) without the explainability mask (REFERENCE.md section 6).

The target frame and ``N`` context frames are concatenated along channels and pass through 7 stride-2
convolutions (16, 32, 64, 128, 256, 256, 256 channels, kernels 7, 5, 3, 3, 3, 3, 3) with ReLU, then a
1x1 convolution to ``6 N`` channels averaged over space and scaled by ``pose_scale`` (0.01 in
SfMLearner): per context frame a translation (metres) and a log-quaternion rotation (the paper's
parameterisation, ``|v|`` = half the angle). The output layer starts at zero, so the initial motion is
the identity.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from superdepth.geometry.pose import pose_vec_to_matrix

POSE_CHANNELS = (16, 32, 64, 128, 256, 256, 256)
POSE_KERNELS = (7, 5, 3, 3, 3, 3, 3)


class PoseOutput(NamedTuple):
    """Motion from the target frame to each context frame.

    - ``translation`` (B, N, 3), metres.
    - ``log_quat`` (B, N, 3), log-quaternion of the rotation.
    - ``transforms`` (B, N, 4, 4): ``T_target_to_context``, mapping a point in the target camera's frame to
      the context camera's frame, ``[[R(log_quat), translation], [0, 1]]``.
    """

    translation: torch.Tensor
    log_quat: torch.Tensor
    transforms: torch.Tensor


class PoseNet(nn.Module):
    """``forward(target (B, C, H, W), context (B, N, C, H, W))`` -> :class:`PoseOutput`.

    Images in [0, 1], normalised inside as ``(image - input_mean) / input_std`` (the same constants as
    :class:`~superdepth.networks.dispnet.DispNet`). The spatial mean makes any ``H, W >= 1`` work.

    Args:
        num_context: N, the number of context frames (paper: 2, a 3-frame snippet).
        in_channels: C, channels of each frame.
        pose_scale: factor on the raw network output (SfMLearner: 0.01) so early predictions are small.
    """

    def __init__(
        self,
        num_context: int = 2,
        in_channels: int = 3,
        pose_scale: float = 0.01,
        input_mean: float = 0.45,
        input_std: float = 0.225,
    ) -> None:
        super().__init__()
        for name, value in (("num_context", num_context), ("in_channels", in_channels)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if not pose_scale > 0:
            raise ValueError(f"pose_scale must be > 0, got {pose_scale}")
        if not input_std > 0:
            raise ValueError(f"input_std must be > 0, got {input_std}")
        self.num_context = num_context
        self.in_channels = in_channels
        self.pose_scale = float(pose_scale)
        self.input_mean = float(input_mean)
        self.input_std = float(input_std)
        layers: list[nn.Module] = []
        channels = in_channels * (num_context + 1)
        for width, kernel in zip(POSE_CHANNELS, POSE_KERNELS):
            layers += [nn.Conv2d(channels, width, kernel, stride=2, padding=kernel // 2), nn.ReLU(inplace=True)]
            channels = width
        self.encoder = nn.Sequential(*layers)
        self.pose_head = nn.Conv2d(channels, 6 * num_context, 1)
        nn.init.zeros_(self.pose_head.weight)
        nn.init.zeros_(self.pose_head.bias)

    def forward(self, target: torch.Tensor, context: torch.Tensor) -> PoseOutput:
        for name, value in (("target", target), ("context", context)):
            if not isinstance(value, torch.Tensor):
                raise TypeError(f"{name} must be a torch.Tensor, got {type(value).__name__}")
        if target.dim() != 4 or target.shape[1] != self.in_channels:
            raise ValueError(
                f"target must have shape (B, {self.in_channels}, H, W), got {tuple(target.shape)}"
            )
        batch, _, height, width = target.shape
        expected = (batch, self.num_context, self.in_channels, height, width)
        if tuple(context.shape) != expected:
            raise ValueError(f"context must have shape (B, N, C, H, W) = {expected}, got {tuple(context.shape)}")
        # Target first, then the context frames in order, as SfMLearner stacks its snippet.
        stacked = torch.cat([target, context.flatten(1, 2)], dim=1)
        features = self.encoder((stacked - self.input_mean) / self.input_std)
        raw = self.pose_head(features).mean(dim=(2, 3))  # (B, 6N)
        pose = self.pose_scale * raw.view(batch, self.num_context, 6)
        translation, log_quat = pose[..., :3], pose[..., 3:]
        return PoseOutput(translation, log_quat, pose_vec_to_matrix(translation, log_quat))
