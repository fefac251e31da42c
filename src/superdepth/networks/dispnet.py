"""DispNet as modified by Godard et al. 2017, with SuperDepth's swappable disparity branches.

Architecture (channel counts at ``width_multiplier=1``):

- Encoder: 7 blocks of two convolutions + ELU, 32-64-128-256-512-512-512 channels, kernels
  7, 5, 3, 3, 3, 3, 3 (both convolutions of a block share the kernel), one stride-2 convolution per
  block, so block ``b`` outputs stride ``2**(b + 1)``. The stride sits in the *first* convolution of
  each block by default (the project's specification; cheaper, the second convolution runs at the
  reduced size); Godard's TensorFlow code strides the second, available as ``stride_first=False``.
- Decoder, from stride 128 back to stride 1, 7 levels with 512-512-256-128-64-32-16 channels: up-sample
  x2 with the *decoder up-sampler* + ELU, crop to the skip tensor's size, concatenate the encoder skip
  (none at stride 1) and, below the coarsest disparity scale, the previous scale's disparity resized
  to this level, then a 3x3 convolution + ELU.
- Disparity branches at the 4 finest decoder levels (strides 8, 4, 2, 1): the *disparity up-sampler*
  ``(C_level, 1, s)`` followed by ``max_disparity * sigmoid`` (Godard: 0.3), one channel, disparity
  as a fraction of image width.

How the paper's text is read where it is ambiguous:

1. "We swap the resize-convolution branches from each of the 4 pyramid scales ... with the sub-pixel
   convolutional branch ... 4 consecutive 2D convolutional layers with 32, 32, 32, 16 layers ...
   re-mapped to the target depth resolution via a pixel re-arrange operation." Read as: each scale has
   one disparity branch, an up-sampler from that scale's decoder *features* (the abstract: "from their
   corresponding low-resolution convolutional features") to one disparity channel at the target
   resolution. In the baseline that branch is a resize-convolution (nearest up-sampling of the features,
   3x3 convolution); SuperDepth swaps in :class:`~superdepth.networks.upsamplers.SubPixel`, whose four
   hidden layers (32, 32, 32, 16, ReLU) are followed by one more convolution to ``s**2`` channels that
   ``PixelShuffle(s)`` rearranges (ESPCN; the 16-channel layer is not itself the ``s**2`` output, since
   that would fix ``s = 4`` for every scale).
2. "Target depth resolution" = the full input resolution for every scale (``disp_resolution="full"``,
   the default), following the paper's use of the high-resolution losses of Godard et al. 2018
   (monodepth2): the
   branch at stride ``2**i`` up-samples by ``s = 2**i`` (the finest branch by ``s = 1``: for the
   sub-pixel branch that is the ESPCN stack with ``PixelShuffle(1)``). ``disp_resolution="native"``
   uses ``s = 1`` everywhere, giving Godard 2017's pyramid (each scale at its own resolution).
3. Each branch type then reads as follows, and at ``s = 1`` the default reduces to Godard's
   ``get_disp`` (a 3x3 convolution + sigmoid) exactly:
   ``resize_conv`` nearest-up features, 3x3 conv to 1 channel; ``deconv`` one transposed convolution
   to 1 channel (kernel a multiple of the stride); ``bilinear`` a 1x1 projection to 1 channel and
   bilinear interpolation (the "naive interpolation" baseline; the two commute, so it interpolates a
   single channel); ``subpixel`` as in 1. The sigmoid is applied after up-sampling, which keeps every
   output inside ``(0, max_disparity)`` whatever the up-sampler learns. The cost of this reading: a
   full-resolution ``resize_conv`` branch expands its features (up to 128 channels at stride 8) to the
   full image size before its convolution, while the sub-pixel branch convolves at low resolution.
4. "Coarser disparity fed into the next level" (Godard: ``upsample_nn(disp, 2)``): with native outputs
   it is nearest-up-sampled x2 as in Godard; with full-resolution outputs it is area-averaged down to
   the next level's size (exact, since sizes are multiples of 32). It is not detached, as in Godard.
5. The decoder's feature up-sampler is a separate choice (default ``resize_conv`` as in Godard's
   ``upconv``): the paper changes the disparity branches, not the feature decoder.

Input: ``(B, 3, H, W)`` RGB in [0, 1], normalised inside the network as ``(image - input_mean) /
input_std`` (defaults 0.45 / 0.225, the monodepth2 constants; Godard feeds [0, 1] unnormalised, which
``input_mean=0, input_std=1`` reproduces). ``H`` and ``W`` must be multiples of 32, so every disparity
scale (strides 1 to 8) and the stride-16 and stride-32 skips have exact sizes; strides 64 and 128 need
not divide the image (320x96 gives 2x5 and 1x3 there), so each up-sampled decoder tensor is cropped to
its skip's size rather than assumed to match.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.checkpoint import checkpoint

from superdepth.checks import SIZE_MULTIPLE, check_image, nearest_valid_size
from superdepth.networks.upsamplers import UpsamplerFactory, build_upsampler

ENCODER_CHANNELS = (32, 64, 128, 256, 512, 512, 512)
ENCODER_KERNELS = (7, 5, 3, 3, 3, 3, 3)
DECODER_CHANNELS = (512, 512, 256, 128, 64, 32, 16)  # decoder levels at strides 64, 32, ..., 2, 1
MAX_SCALES = 4
DISP_RESOLUTIONS = ("full", "native")


def _conv_elu(in_channels: int, out_channels: int, kernel_size: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel_size, stride=stride, padding=kernel_size // 2),
        nn.ELU(inplace=True),
    )


def _resize_disparity(disp: torch.Tensor, from_stride: int, to_stride: int) -> torch.Tensor:
    """Resample a disparity map from one output stride to another (sizes are exact multiples).

    Disparity is a fraction of the width, so its values need no rescaling. Python-int factors (not
    sizes read from tensors) keep the graph exportable.
    """
    if from_stride == to_stride:
        return disp
    if from_stride < to_stride:
        # Area averaging: the full-resolution output summarised at the coarser decoder level.
        return F.avg_pool2d(disp, to_stride // from_stride)
    return F.interpolate(disp, scale_factor=float(from_stride // to_stride), mode="nearest")  # upsample_nn


def _in_layout_of(disp: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
    """``disp`` (B, 1, h, w) as a view with channels_last strides when ``features`` are channels_last.

    ``torch.cat`` returns a contiguous (NCHW) tensor unless every input suggests channels_last, and a one-channel
    map from ``avg_pool2d`` or ``interpolate`` has NCHW strides. Concatenated with channels_last features it made
    the decoder convolution's input NCHW, interleaved by the cat and converted back by the convolution: two
    copies of the level's whole input. With one channel both layouts address the same memory, so the view is free.
    """
    if features.is_contiguous() or not features.is_contiguous(memory_format=torch.channels_last):
        return disp
    return disp.squeeze(1).unsqueeze(-1).permute(0, 3, 1, 2)  # strides (h w, 1, w, 1): a view, no copy


class DisparityBranch(nn.Module):
    """Decoder features ``(B, C, h, w)`` -> disparity ``(B, 1, h * s, w * s)`` in (0, max_disparity).

    Holds one up-sampler ``(C, 1, s)``; the bounded activation follows it (fraction of image width).
    ``initial_disparity`` shifts the logit by a constant so that a freshly initialised branch (logits near
    0) predicts about that disparity instead of ``max_disparity / 2``; ``None`` keeps Godard's plain sigmoid.
    """

    def __init__(self, upsampler: nn.Module, max_disparity: float, initial_disparity: float | None = None) -> None:
        super().__init__()
        self.upsampler = upsampler
        self.max_disparity = float(max_disparity)
        if initial_disparity is None:
            self.logit_offset = 0.0
        else:
            if not 0.0 < initial_disparity < max_disparity:
                raise ValueError(
                    f"initial_disparity must lie in (0, max_disparity={max_disparity}), got {initial_disparity}"
                )
            fraction = initial_disparity / max_disparity
            self.logit_offset = math.log(fraction / (1.0 - fraction))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Always float32 (float64 for float64 features), also under autocast: a bfloat16 sigmoid output keeps
        8 significant bits, i.e. disparity steps of 0.5-2 px at 1024 px width for d >= 0.1, which the losses'
        float32 warps would then take for real structure. The logits themselves may come from bfloat16
        convolutions (relative disparity steps under 0.5 %)."""
        logits = self.upsampler(features)
        if logits.dtype not in (torch.float32, torch.float64):
            logits = logits.float()
        return self.max_disparity * torch.sigmoid(logits + self.logit_offset)

    def extra_repr(self) -> str:
        return f"max_disparity={self.max_disparity}, logit_offset={self.logit_offset:.4g}"


class DispNet(nn.Module):
    """Single-image disparity network: ``image (B, 3, H, W)`` in [0, 1] -> list of disparity maps.

    Returns ``num_scales`` tensors, finest first; scale ``i`` is ``(B, 1, H, W)`` with
    ``disp_resolution="full"`` and ``(B, 1, H / 2**i, W / 2**i)`` with ``"native"``; values are
    disparities as a fraction of image width in ``(0, max_disparity)``.

    Args:
        disp_upsampler: up-sampler of the disparity branches, a name from
            :data:`~superdepth.networks.upsamplers.UPSAMPLERS` or a factory ``(in, out, s) -> module``
            (``conf/upsampler/*.yaml`` instantiate to such factories). ``"subpixel"`` is SuperDepth's.
        decoder_upsampler: up-sampler of the decoder features (x2 per level); Godard: ``"resize_conv"``.
        disp_resolution: ``"full"`` (every scale at the input resolution) or ``"native"``.
        num_scales: number of disparity scales, 1 to 4 (the finest ones).
        max_disparity: upper bound of the disparity activation, as a fraction of width (Godard: 0.3).
        width_multiplier: scales every encoder/decoder channel count (1 = the paper's network; smaller
            values give fast networks for tests). The up-sampler's own hidden widths are not scaled.
        stride_first: put each encoder block's stride in its first convolution (see module docstring).
        input_mean, input_std: input normalisation ``(image - mean) / std``.
        checkpoint_encoder: in training, keep only each encoder block's output and recompute the block's inner
            activation in the backward pass (``torch.utils.checkpoint``, non-reentrant): less activation memory
            for one more encoder forward per step; the gradients are the same.
        checkpoint_disparity_branches: in training, keep only each disparity branch's input (a decoder level's
            output, kept anyway for the next level) and recompute the branch in the backward pass: its hidden
            layers at the output resolution (a full-resolution sub-pixel branch's four 16-32 channel maps at the
            finest scale, a resize-conv branch's up-sampled features) hold most of the network's activations.
            The gradients are the same.
    """

    def __init__(
        self,
        disp_upsampler: str | UpsamplerFactory = "resize_conv",
        decoder_upsampler: str | UpsamplerFactory = "resize_conv",
        disp_resolution: str = "full",
        num_scales: int = MAX_SCALES,
        max_disparity: float = 0.3,
        width_multiplier: float = 1.0,
        stride_first: bool = True,
        input_mean: float = 0.45,
        input_std: float = 0.225,
        initial_disparity: float | None = None,
        checkpoint_encoder: bool = False,
        checkpoint_disparity_branches: bool = False,
    ) -> None:
        super().__init__()
        if disp_resolution not in DISP_RESOLUTIONS:
            raise ValueError(f"disp_resolution must be one of {DISP_RESOLUTIONS}, got {disp_resolution!r}")
        if isinstance(num_scales, bool) or not isinstance(num_scales, int) or not 1 <= num_scales <= MAX_SCALES:
            raise ValueError(f"num_scales must be an int in [1, {MAX_SCALES}], got {num_scales!r}")
        if not max_disparity > 0:
            raise ValueError(f"max_disparity must be > 0 (a fraction of image width), got {max_disparity}")
        if not width_multiplier > 0:
            raise ValueError(f"width_multiplier must be > 0, got {width_multiplier}")
        if not input_std > 0:
            raise ValueError(f"input_std must be > 0, got {input_std}")
        self.disp_resolution = disp_resolution
        self.num_scales = num_scales
        self.max_disparity = float(max_disparity)
        self.input_mean = float(input_mean)
        self.input_std = float(input_std)
        self.checkpoint_encoder = bool(checkpoint_encoder)
        self.checkpoint_disparity_branches = bool(checkpoint_disparity_branches)

        def scaled(channels: int) -> int:
            return max(1, round(channels * width_multiplier))

        enc_channels = [scaled(c) for c in ENCODER_CHANNELS]
        dec_channels = [scaled(c) for c in DECODER_CHANNELS]
        self.encoder = nn.ModuleList()
        in_channels = 3
        for channels, kernel in zip(enc_channels, ENCODER_KERNELS):
            first_stride, second_stride = (2, 1) if stride_first else (1, 2)
            self.encoder.append(
                nn.Sequential(
                    _conv_elu(in_channels, channels, kernel, first_stride),
                    _conv_elu(channels, channels, kernel, second_stride),
                )
            )
            in_channels = channels

        num_levels = len(DECODER_CHANNELS)
        # Decoder level j outputs stride 2**(num_levels - 1 - j); its skip is the encoder block with that
        # output stride, block num_levels - 2 - j (none for the last, full-resolution level).
        self.level_strides = tuple(2 ** (num_levels - 1 - j) for j in range(num_levels))
        self.disp_strides = tuple(2**i for i in range(num_scales))  # finest first
        self.decoder_upsamplers = nn.ModuleList()
        self.decoder_convs = nn.ModuleList()
        self.disp_branches = nn.ModuleList()  # coarsest first, in decoder order
        in_channels = enc_channels[-1]
        for j, channels in enumerate(dec_channels):
            stride = self.level_strides[j]
            skip_channels = enc_channels[num_levels - 2 - j] if j < num_levels - 1 else 0
            fed_disparity = 1 if 2 * stride in self.disp_strides else 0
            self.decoder_upsamplers.append(build_upsampler(decoder_upsampler, in_channels, channels, 2))
            self.decoder_convs.append(_conv_elu(channels + skip_channels + fed_disparity, channels, 3))
            if stride in self.disp_strides:
                scale_factor = stride if disp_resolution == "full" else 1
                branch_upsampler = build_upsampler(disp_upsampler, channels, 1, scale_factor)
                self.disp_branches.append(DisparityBranch(branch_upsampler, max_disparity, initial_disparity))
            in_channels = channels
        self.disp_scale_factors = tuple(
            (s if disp_resolution == "full" else 1) for s in self.disp_strides
        )  # finest first

    def check_input(self, image: torch.Tensor) -> None:
        """Raise a ``ValueError`` naming the nearest valid size unless ``image`` is (B, 3, 32k, 32l)."""
        check_image(image, "image", channels=3)
        height, width = image.shape[-2:]
        if height % SIZE_MULTIPLE or width % SIZE_MULTIPLE:
            valid_h, valid_w = nearest_valid_size(int(height), int(width))
            raise ValueError(
                f"DispNet needs an image height and width that are multiples of {SIZE_MULTIPLE}; got "
                f"image of shape {tuple(image.shape)} ({width}x{height}, WxH); the nearest valid size "
                f"is {valid_w}x{valid_h} (WxH)"
            )

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        """``image`` (B, 3, H, W) in [0, 1] -> ``num_scales`` disparity maps (B, 1, h_i, w_i), finest first."""
        self.check_input(image)
        x = (image - self.input_mean) / self.input_std
        skips: list[torch.Tensor] = []
        training = self.training and torch.is_grad_enabled()
        recompute = self.checkpoint_encoder and training
        for block in self.encoder:
            x = checkpoint(block, x, use_reentrant=False) if recompute else block(x)
            skips.append(x)

        num_levels = len(self.decoder_convs)
        disparities: list[torch.Tensor] = []
        branches = iter(self.disp_branches)
        recompute_branches = self.checkpoint_disparity_branches and training
        for j in range(num_levels):
            skip = skips[num_levels - 2 - j] if j < num_levels - 1 else None
            target_size = tuple(skip.shape[-2:]) if skip is not None else tuple(image.shape[-2:])
            upsampler = self.decoder_upsamplers[j]
            # In place only on a tensor known to be new: a factory's module may return its input, or an output its
            # own backward reads.
            x = F.elu(upsampler(x), inplace=bool(getattr(upsampler, "output_is_new", False)))
            # Stride-2 convolutions round odd sizes up, so the x2 up-sampling can be one row/column
            # larger than the skip; crop it rather than assume power-of-two sizes. Only then: even a slice that
            # keeps every pixel costs a zero-filled full-size copy of its gradient in the backward pass.
            if tuple(x.shape[-2:]) != target_size:
                x = x[..., : target_size[0], : target_size[1]]
            parts = [x] if skip is None else [x, skip]
            stride = self.level_strides[j]
            if 2 * stride in self.disp_strides:
                # The previous scale's disparity has output stride 2 * stride / its up-sampling factor.
                previous_stride = 2 * stride // self.disp_scale_factors[self.disp_strides.index(2 * stride)]
                # In the features' dtype: a float32 disparity would promote the whole concatenation.
                fed = _resize_disparity(disparities[-1], previous_stride, stride).to(x.dtype)
                parts.append(_in_layout_of(fed, x))
            x = self.decoder_convs[j](torch.cat(parts, dim=1))
            if stride in self.disp_strides:
                branch = next(branches)
                # Non-reentrant checkpointing replays the forward under the autocast state it was called in.
                disparities.append(checkpoint(branch, x, use_reentrant=False) if recompute_branches else branch(x))
        return disparities[::-1]

    @property
    def finest_first_branches(self) -> Sequence[DisparityBranch]:
        """The disparity branches ordered like the outputs, finest first."""
        return list(self.disp_branches)[::-1]
