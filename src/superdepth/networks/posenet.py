"""Pose network: SfMLearner's (Zhou et al. 2017) without the explainability mask.

The target frame and ``N`` context frames are concatenated along channels and pass through 7 stride-2
convolutions (16, 32, 64, 128, 256, 256, 256 channels, kernels 7, 5, 3, 3, 3, 3, 3) with ReLU, then a
1x1 convolution to ``6 N`` channels averaged over space: per context frame a translation (metres) and a
log-quaternion rotation (the paper's parameterisation, ``|v|`` = half the angle).

Two choices differ from SfMLearner's code, both measured on the synthetic world (docs/odometry.md):

- **Output scales.** SfMLearner multiplies all six outputs by 0.01, which suits a scale-free monocular net
  whose translations are small and arbitrary. Here depth comes from a stereo-trained net, so translations are
  metric, about 1 m per frame at 10 Hz: a raw output of ~100 would be needed, which Adam reaches only after
  hundreds of steps (pose-only training on true depth, 60 steps: 0.01 m learned for a true 0.94 m). The
  translation is therefore taken as is (``translation_scale=1``) and only the rotation, a few hundredths of a
  radian per frame, keeps the small factor (``rotation_scale=0.01``).
- **Initialisation.** He-normal convolutions with zero biases instead of PyTorch's default (uniform weights
  and biases): with the default, 44 % of the last layer's channels are dead (never positive) on the first
  batch and the pooled features vary by ~2 % across inputs, so the head can hardly tell inputs apart; with He
  init 5-11 % are dead and they vary by ~45 %. The head starts small but not at zero (normal, std 1e-3), so
  the first motion is close to the identity and the encoder gets a gradient from the first step (an exactly
  zero head passes none back).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from superdepth.checks import check_image, check_tensor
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
        translation_scale: factor on the raw translation outputs (metres per unit; 1: metric translations,
            see the module docstring; SfMLearner: 0.01).
        rotation_scale: factor on the raw log-quaternion outputs (radians per unit; SfMLearner: 0.01).
        head_init_std: standard deviation of the output layer's initial weights (its bias starts at zero);
            0 gives an exactly zero head (the identity motion for every input, but no gradient to the encoder
            on the first step).
    """

    def __init__(
        self,
        num_context: int = 2,
        in_channels: int = 3,
        translation_scale: float = 1.0,
        rotation_scale: float = 0.01,
        head_init_std: float = 1e-3,
        input_mean: float = 0.45,
        input_std: float = 0.225,
    ) -> None:
        super().__init__()
        for name, value in (("num_context", num_context), ("in_channels", in_channels)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        for name, value in (("translation_scale", translation_scale), ("rotation_scale", rotation_scale)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"{name} must be a number > 0, got {value!r}")
        if isinstance(head_init_std, bool) or not isinstance(head_init_std, (int, float)) or not head_init_std >= 0:
            raise ValueError(f"head_init_std must be a number >= 0, got {head_init_std!r}")
        if not input_std > 0:
            raise ValueError(f"input_std must be > 0, got {input_std}")
        self.num_context = num_context
        self.in_channels = in_channels
        self.translation_scale = float(translation_scale)
        self.rotation_scale = float(rotation_scale)
        self.input_mean = float(input_mean)
        self.input_std = float(input_std)
        layers: list[nn.Module] = []
        channels = in_channels * (num_context + 1)
        for width, kernel in zip(POSE_CHANNELS, POSE_KERNELS):
            conv = nn.Conv2d(channels, width, kernel, stride=2, padding=kernel // 2)
            nn.init.kaiming_normal_(conv.weight, nonlinearity="relu")
            nn.init.zeros_(conv.bias)
            layers += [conv, nn.ReLU(inplace=True)]
            channels = width
        self.encoder = nn.Sequential(*layers)
        self.pose_head = nn.Conv2d(channels, 6 * num_context, 1)
        nn.init.normal_(self.pose_head.weight, std=float(head_init_std))
        nn.init.zeros_(self.pose_head.bias)

    def forward(self, target: torch.Tensor, context: torch.Tensor) -> PoseOutput:
        check_tensor(context, "context")
        check_image(target, "target", channels=self.in_channels)
        batch, _, height, width = target.shape
        expected = (batch, self.num_context, self.in_channels, height, width)
        if tuple(context.shape) != expected:
            raise ValueError(f"context must have shape (B, N, C, H, W) = {expected}, got {tuple(context.shape)}")
        # Target first, then the context frames in order, as SfMLearner stacks its snippet.
        stacked = torch.cat([target, context.flatten(1, 2)], dim=1)
        features = self.encoder((stacked - self.input_mean) / self.input_std)
        raw = self.pose_head(features).mean(dim=(2, 3)).view(batch, self.num_context, 6)
        translation = self.translation_scale * raw[..., :3]
        log_quat = self.rotation_scale * raw[..., 3:]
        return PoseOutput(translation, log_quat, pose_vec_to_matrix(translation, log_quat))
