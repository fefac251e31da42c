"""Training objectives: the stereo loss of Eq. 3 over pyramid scales and the multi-view pose loss of Eq. 8."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.utils.checkpoint import checkpoint

from superdepth.checks import check_image, check_number, check_same_shape, check_shape
from superdepth.geometry.warp import STEREO_DIRECTIONS, stereo_warp, view_warp
from superdepth.losses.photometric import local_moments, photometric_error
from superdepth.losses.regularizers import edge_aware_smoothness, edge_weights, occlusion_regularization

MULTI_VIEW_REDUCTIONS = ("mean", "min")


def _check_alpha(alpha: float) -> float:
    return check_number(alpha, "alpha", minimum=0.0, maximum=1.0, expected="a float in [0, 1]")


def _check_weight(value: float, name: str) -> float:
    return check_number(value, name, minimum=0.0, expected="a non-negative float")


def _check_stereo_pair(target: Tensor, source: Tensor) -> None:
    check_image(target, "target")
    check_image(source, "source")
    check_same_shape(target, source, ("target", "source"), " (B, C, H, W)")


def _check_level_disparity(disparity: Tensor, image: Tensor, name: str) -> None:
    """A disparity level must be (B, 1, h, w) with 2 <= h <= H and 2 <= w <= W of the (B, C, H, W) image."""
    check_shape(disparity, name, ("B", "1", "h", "w"))  # dimensions only: the sizes are checked below
    batch, height, width = image.shape[0], image.shape[-2], image.shape[-1]
    h, w = disparity.shape[-2:]
    if disparity.shape[0] != batch or disparity.shape[1] != 1:
        raise ValueError(f"{name} must have shape ({batch}, 1, h, w) to match the images, got {tuple(disparity.shape)}")
    if not (2 <= h <= height and 2 <= w <= width):
        raise ValueError(f"{name} must be between 2x2 and the image size {height}x{width} (h x w), got {h}x{w}")


def _resize_image(image: Tensor, size: tuple[int, int]) -> Tensor:
    """(B, C, H, W) -> (B, C, h, w) for h <= H, w <= W by area averaging (a box filter, no aliasing)."""
    if tuple(image.shape[-2:]) == size:
        return image
    return F.interpolate(image, size=size, mode="area")


def _photometric_mean(
    target: Tensor, reconstruction: Tensor, alpha: float, moments: tuple[Tensor, Tensor] | None
) -> Tensor:
    return photometric_error(target, reconstruction, alpha, moments).mean()


def _upsample_disparity(disparity: Tensor, size: tuple[int, int]) -> Tensor:
    """Bilinear resize; the values need no rescaling because disparity is a fraction of the width."""
    if tuple(disparity.shape[-2:]) == size:
        return disparity
    return F.interpolate(disparity, size=size, mode="bilinear", align_corners=False)


class StereoLoss(nn.Module):
    """Eq. 3 summed over a disparity pyramid: ``L_p + lambda_1 * L_s / 2**i + lambda_2 * L_o`` at level ``i``.

    Every term is a mean over pixels and batch, and the level losses are averaged over the levels used
    ("averaged per-pixel, pyramid-scale and image batch"). Level ``i``'s smoothness weight decays as
    ``1 / 2**i`` (weight 1 at level 0, the finest).

    Where each level's photometric error is measured:

    - ``full_resolution=False`` (Godard et al. 2017): target and source are area-downsampled to the
      level's size and the source is warped there.
    - ``full_resolution=True`` (monodepth2): the level's disparity is upsampled bilinearly to the images'
      size and compared at full resolution.

    A level already at the images' size (as every output of the sub-pixel decoder is) is used as is in
    either mode. Smoothness is always computed on the level's own disparity against the target image
    area-downsampled to that level's size; occlusion regularisation on the level's own disparity.

    Args:
        alpha: SSIM weight alpha_1 of Eq. 4.
        smoothness_weight: lambda_1.
        occlusion_weight: lambda_2.
        num_scales: use only the first ``num_scales`` levels (finest first); None uses all given.
        full_resolution: measure the photometric error at the images' size (see above).
        direction: ``"right_to_left"`` when the target is the left view and the source the right one (the
            disparity belongs to the left view); ``"left_to_right"`` for the opposite pair. See
            :func:`superdepth.geometry.warp.stereo_warp`.
        smoothness_mean_normalize: divide disparities by their mean inside the smoothness term
            (monodepth2); off by default, as in the paper.
        recompute_photometric: in training, keep only each level's reconstruction for the backward pass and
            recompute its photometric error map (SSIM's local moments and products, the L1 term) there
            (``torch.utils.checkpoint``): the same values and gradients, the fused error's three full-size
            float32 maps no longer kept per level, and one more evaluation of the error maps per step
            (docs/training.md has the measurements).
    """

    def __init__(
        self,
        alpha: float = 0.85,
        smoothness_weight: float = 0.1,
        occlusion_weight: float = 0.01,
        num_scales: int | None = None,
        full_resolution: bool = False,
        direction: str = "right_to_left",
        smoothness_mean_normalize: bool = False,
        recompute_photometric: bool = False,
    ) -> None:
        super().__init__()
        self.alpha = _check_alpha(alpha)
        self.smoothness_weight = _check_weight(smoothness_weight, "smoothness_weight")
        self.occlusion_weight = _check_weight(occlusion_weight, "occlusion_weight")
        if num_scales is not None and (isinstance(num_scales, bool) or not isinstance(num_scales, int)):
            raise TypeError(f"num_scales must be an int >= 1 or None, got {type(num_scales).__name__}")
        if num_scales is not None and num_scales < 1:
            raise ValueError(f"num_scales must be >= 1 or None, got {num_scales}")
        self.num_scales = num_scales
        self.full_resolution = bool(full_resolution)
        if direction not in STEREO_DIRECTIONS:
            raise ValueError(f"direction must be one of {STEREO_DIRECTIONS}, got {direction!r}")
        self.direction = direction
        self.smoothness_mean_normalize = bool(smoothness_mean_normalize)
        self.recompute_photometric = bool(recompute_photometric)

    def extra_repr(self) -> str:
        return (
            f"alpha={self.alpha}, smoothness_weight={self.smoothness_weight}, "
            f"occlusion_weight={self.occlusion_weight}, num_scales={self.num_scales}, "
            f"full_resolution={self.full_resolution}, direction={self.direction!r}, "
            f"recompute_photometric={self.recompute_photometric}"
        )

    def _levels(self, disparities: Sequence[Tensor]) -> list[Tensor]:
        if isinstance(disparities, Tensor) or not isinstance(disparities, Sequence):
            raise TypeError(
                "disparities must be a sequence (list or tuple) of (B, 1, h_i, w_i) tensors, finest first; "
                f"got {type(disparities).__name__} (wrap a single map in a list)"
            )
        if len(disparities) == 0:
            raise ValueError("disparities must contain at least one disparity map, got an empty sequence")
        if self.num_scales is None:
            return list(disparities)
        if self.num_scales > len(disparities):
            raise ValueError(f"num_scales={self.num_scales} but only {len(disparities)} disparity levels were given")
        return list(disparities[: self.num_scales])

    def _aligned(self, disparity: Tensor, image: Tensor) -> tuple[Tensor, Tensor]:
        """The disparity and the image at the resolution where the photometric error is measured."""
        if self.full_resolution:
            return _upsample_disparity(disparity, (image.shape[-2], image.shape[-1])), image
        return disparity, _resize_image(image, (disparity.shape[-2], disparity.shape[-1]))

    def _photometric_mean(
        self, target: Tensor, reconstruction: Tensor, moments: tuple[Tensor, Tensor] | None
    ) -> Tensor:
        """The level's mean photometric error; with ``recompute_photometric`` (and a graph to keep) its maps are
        recomputed in the backward pass instead of kept."""
        if self.recompute_photometric and torch.is_grad_enabled() and reconstruction.requires_grad:
            # Non-reentrant: keyword arguments, autocast state and the shared moments' graph are handled.
            return checkpoint(_photometric_mean, target, reconstruction, self.alpha, moments, use_reentrant=False)
        return _photometric_mean(target, reconstruction, self.alpha, moments)

    def reconstruct(self, disparity: Tensor, source: Tensor) -> Tensor:
        """Target view synthesised from ``source`` with one level's disparity, as the loss sees it.

        Args:
            disparity: (B, 1, h, w) disparity of the target view, fraction of image width.
            source: (B, C, H, W) source image (the right view for ``"right_to_left"``).

        Returns:
            (B, C, H, W) when ``full_resolution`` is set, otherwise (B, C, h, w).
        """
        check_image(source, "source")
        _check_level_disparity(disparity, source, "disparity")
        disparity, source = self._aligned(disparity, source)
        return stereo_warp(source, disparity, direction=self.direction)

    def error_map(self, disparity: Tensor, target: Tensor, source: Tensor) -> Tensor:
        """Per-pixel photometric error (Eq. 4) of one level, e.g. ``disparities[0]`` for logging.

        Returns:
            (B, 1, H, W) when ``full_resolution`` is set, otherwise (B, 1, h, w) at the disparity's size.
        """
        _check_stereo_pair(target, source)
        _check_level_disparity(disparity, target, "disparity")
        reconstruction = self.reconstruct(disparity, source)
        target = target if self.full_resolution else _resize_image(target, tuple(reconstruction.shape[-2:]))
        return photometric_error(target, reconstruction, self.alpha)

    def forward(
        self, disparities: Sequence[Tensor], target: Tensor, source: Tensor
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Stereo loss of one batch.

        Args:
            disparities: (B, 1, h_i, w_i) disparities of the target view, finest first, fraction of image
                width, h_i <= H and w_i <= W.
            target: (B, C, H, W) target image I_t (the left view for ``"right_to_left"``), values in [0, 1].
            source: (B, C, H, W) source image I_s.

        Returns:
            ``(loss, terms)``: the scalar loss with its graph, and detached scalars: ``"photometric"``,
            ``"smoothness"``, ``"occlusion"`` are the level-averaged contributions to the loss (weights and
            the 1 / 2**i decay included, so they add up to ``"total"``); ``"photometric/i"``,
            ``"smoothness/i"``, ``"occlusion/i"`` are level i's raw, unweighted means.
        """
        levels = self._levels(disparities)
        _check_stereo_pair(target, source)
        for index, disparity in enumerate(levels):
            _check_level_disparity(disparity, target, f"disparities[{index}]")

        terms: dict[str, Tensor] = {}
        photometric_sum = target.new_zeros(())
        smoothness_sum = target.new_zeros(())
        occlusion_sum = target.new_zeros(())
        # What depends on the target image alone (its SSIM moments, its edge weights) is computed once per size:
        # every level of the sub-pixel decoder, and every level with full_resolution, compares at the same size.
        # Sharing a node changes no value and no gradient (autograd adds the uses up); it saves compute and memory.
        moments: dict[tuple[int, int], tuple[Tensor, Tensor] | None] = {}
        weights: dict[tuple[int, int], tuple[Tensor, Tensor]] = {}
        for index, disparity in enumerate(levels):
            warp_disparity, warp_source = self._aligned(disparity, source)
            warp_target = target if self.full_resolution else _resize_image(target, tuple(disparity.shape[-2:]))
            reconstruction = stereo_warp(warp_source, warp_disparity, direction=self.direction)
            size = (warp_target.shape[-2], warp_target.shape[-1])
            if size not in moments:
                moments[size] = local_moments(warp_target) if self.alpha > 0 and min(size) >= 2 else None
            photometric = self._photometric_mean(warp_target, reconstruction, moments[size])
            level_size = (disparity.shape[-2], disparity.shape[-1])
            smoothness_image = _resize_image(target, level_size)
            if level_size not in weights:
                weights[level_size] = edge_weights(smoothness_image)
            smoothness = edge_aware_smoothness(
                disparity, smoothness_image, self.smoothness_mean_normalize, weights=weights[level_size]
            )
            occlusion = occlusion_regularization(disparity)

            photometric_sum = photometric_sum + photometric
            smoothness_sum = smoothness_sum + self.smoothness_weight * smoothness / 2**index
            occlusion_sum = occlusion_sum + self.occlusion_weight * occlusion
            terms[f"photometric/{index}"] = photometric.detach()
            terms[f"smoothness/{index}"] = smoothness.detach()
            terms[f"occlusion/{index}"] = occlusion.detach()

        num_levels = len(levels)
        loss = (photometric_sum + smoothness_sum + occlusion_sum) / num_levels
        terms["photometric"] = (photometric_sum / num_levels).detach()
        terms["smoothness"] = (smoothness_sum / num_levels).detach()
        terms["occlusion"] = (occlusion_sum / num_levels).detach()
        terms["total"] = loss.detach()
        return loss, terms


class MultiViewLoss(nn.Module):
    """Multi-view photometric loss of Eq. 8 that trains the pose network.

    Every context frame is warped into the target view with the target's depth and the predicted pose
    (:func:`superdepth.geometry.warp.view_warp`); the error ``alpha_2 * (1 - SSIM) / 2 + (1 - alpha_2) * L1``
    counts only where the warp's whole bilinear footprint lies inside the context image (samples that would
    mix in padding bias the gradient towards zero motion; see ``view_warp``), with border padding.

    Args:
        alpha: SSIM weight alpha_2 of Eq. 8 (0.05 in the paper: mostly L1, because consecutive frames are
            not fronto-parallel).
        reduction: ``"mean"``: each context's error is averaged over its valid pixels (pooled over the
            batch), then over contexts (the paper's sum over s in S, normalised); a context with no valid
            pixel in the batch counts as 0. ``"min"``: per-pixel minimum over the contexts that
            see the pixel (monodepth2), averaged over pixels seen by at least one context.
    """

    def __init__(self, alpha: float = 0.05, reduction: str = "mean") -> None:
        super().__init__()
        self.alpha = _check_alpha(alpha)
        if reduction not in MULTI_VIEW_REDUCTIONS:
            raise ValueError(f"reduction must be one of {MULTI_VIEW_REDUCTIONS}, got {reduction!r}")
        self.reduction = reduction

    def extra_repr(self) -> str:
        return f"alpha={self.alpha}, reduction={self.reduction!r}"

    def reconstruct(
        self, contexts: Tensor, depth: Tensor, T_target_to_context: Tensor, K: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Each context frame warped into the target view.

        Args: as :meth:`forward`.

        Returns:
            ``(warped, valid)``: (B, N, C, H, W) reconstructions of the target and (B, N, 1, H, W) float masks,
            1 where the whole bilinear footprint of the sample lies inside the context image.
        """
        check_shape(contexts, "contexts", ("B", "N", "C", "H", "W"))
        batch, num_contexts, channels, height, width = contexts.shape
        self._check_geometry(depth, T_target_to_context, K, batch, num_contexts, height, width)
        # Fold the contexts into the batch: one warp call for all of them.
        warped, valid = view_warp(
            contexts.reshape(batch * num_contexts, channels, height, width),
            depth.repeat_interleave(num_contexts, dim=0),
            T_target_to_context.flatten(0, 1),
            K.repeat_interleave(num_contexts, dim=0),
            padding_mode="border",
        )
        return (
            warped.reshape(batch, num_contexts, channels, height, width),
            valid.reshape(batch, num_contexts, 1, height, width),
        )

    @staticmethod
    def _check_geometry(
        depth: Tensor, T_target_to_context: Tensor, K: Tensor, batch: int, num_contexts: int, height: int, width: int
    ) -> None:
        # Dimensions only (string entries match any size): the sizes are checked below, with messages of their own.
        check_shape(depth, "depth", (f"{batch}", "1", f"{height}", f"{width}"))
        if depth.shape[0] != batch or depth.shape[1] != 1:
            raise ValueError(f"depth must have shape ({batch}, 1, {height}, {width}), got {tuple(depth.shape)}")
        if tuple(depth.shape[-2:]) != (height, width):
            raise ValueError(
                f"depth must be at the images' resolution {height}x{width}, got {tuple(depth.shape)}; upsample "
                "the disparity to the image size before converting it to depth"
            )
        check_shape(T_target_to_context, "T_target_to_context", (f"{batch}", f"{num_contexts}", "4", "4"))
        if tuple(T_target_to_context.shape[:2]) != (batch, num_contexts) or tuple(
            T_target_to_context.shape[2:]
        ) not in ((4, 4), (3, 4)):
            raise ValueError(
                f"T_target_to_context must have shape ({batch}, {num_contexts}, 4, 4) or "
                f"({batch}, {num_contexts}, 3, 4), got {tuple(T_target_to_context.shape)}"
            )
        check_shape(K, "K", (f"{batch}", "3", "3"))
        if tuple(K.shape) != (batch, 3, 3):
            raise ValueError(f"K must have shape ({batch}, 3, 3), got {tuple(K.shape)}")

    def forward(
        self, target: Tensor, contexts: Tensor, depth: Tensor, T_target_to_context: Tensor, K: Tensor
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Multi-view loss of one batch.

        Args:
            target: (B, C, H, W) target frame I_t, values in [0, 1].
            contexts: (B, N, C, H, W) context frames I_s, N >= 1.
            depth: (B, 1, H, W) depth of the target view in metres, at the images' resolution (the system
                converts the full-resolution disparity with the focal length and stereo baseline); a depth
                of another size raises ValueError rather than being resized, because resizing depth and
                resizing disparity before conversion differ.
            T_target_to_context: (B, N, 4, 4) (or (B, N, 3, 4)) rigid transforms mapping points from the
                target camera frame to each context camera frame (x_{t->s}), translation in metres.
            K: (B, 3, 3) intrinsics of the images at (H, W), pixels.

        Returns:
            ``(loss, terms)``: the scalar loss, and detached scalars ``"total"``, ``"photometric/n"`` (context
            n's error averaged over its valid pixels) and ``"valid_fraction"`` (share of pixels the loss
            counts). An empty mask contributes 0 rather than NaN.
        """
        check_image(target, "target")
        check_shape(contexts, "contexts", ("B", "N", "C", "H", "W"))
        if contexts.shape[0] != target.shape[0] or contexts.shape[2:] != target.shape[1:]:
            raise ValueError(
                f"contexts must have shape ({target.shape[0]}, N, {target.shape[1]}, {target.shape[2]}, "
                f"{target.shape[3]}) to match target, got {tuple(contexts.shape)}"
            )
        if contexts.shape[1] < 1:
            raise ValueError(f"contexts must hold at least one frame (N >= 1), got {tuple(contexts.shape)}")
        num_contexts = contexts.shape[1]

        warped, valid = self.reconstruct(contexts, depth, T_target_to_context, K)
        errors = photometric_error(
            target.repeat_interleave(num_contexts, dim=0), warped.flatten(0, 1), self.alpha
        ).reshape(target.shape[0], num_contexts, 1, target.shape[2], target.shape[3])
        is_valid = valid > 0.5
        valid_weight = is_valid.to(errors.dtype)

        terms: dict[str, Tensor] = {}
        per_context = (errors * valid_weight).sum(dim=(0, 2, 3, 4)) / valid_weight.sum(dim=(0, 2, 3, 4)).clamp_min(1.0)
        for index in range(num_contexts):
            terms[f"photometric/{index}"] = per_context[index].detach()

        if self.reduction == "mean":
            loss = per_context.mean()
            terms["valid_fraction"] = is_valid.float().mean().detach()
        else:
            # Unseen pixels must never win the minimum; where() keeps the infinity out of the gradient.
            masked = torch.where(is_valid, errors, torch.full_like(errors, float("inf")))
            minimum = masked.min(dim=1).values
            seen = is_valid.any(dim=1)
            minimum = torch.where(seen, minimum, torch.zeros_like(minimum))
            loss = minimum.sum() / seen.sum().clamp_min(1)
            terms["valid_fraction"] = seen.float().mean().detach()
        terms["total"] = loss.detach()
        return loss, terms
