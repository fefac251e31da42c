"""Disparity regularisers of Eq. 3: edge-aware smoothness (Eq. 5) and occlusion regularisation (Eq. 6)."""

from __future__ import annotations

from torch import Tensor

from superdepth.checks import check_image, check_tensor


def _check_disparity(disparity: Tensor) -> None:
    check_image(disparity, "disparity", channels=1)


def edge_weights(image: Tensor) -> tuple[Tensor, Tensor]:
    """The image's factors of Eq. 5, ``exp(-|dx I|)`` (B, 1, H, W - 1) and ``exp(-|dy I|)`` (B, 1, H - 1, W), the
    gradient averaged over channels: computed once for an image that weights several disparity levels."""
    image_dx = (image[..., :, :-1] - image[..., :, 1:]).abs().mean(dim=1, keepdim=True)
    image_dy = (image[..., :-1, :] - image[..., 1:, :]).abs().mean(dim=1, keepdim=True)
    return (-image_dx).exp(), (-image_dy).exp()


def edge_aware_smoothness(
    disparity: Tensor, image: Tensor, mean_normalize: bool = False, weights: tuple[Tensor, Tensor] | None = None
) -> Tensor:
    """Edge-aware smoothness ``|dx d| exp(-|dx I|) + |dy d| exp(-|dy I|)`` (Eq. 5), averaged.

    Gradients are forward differences between neighbouring pixels, so the x term has W - 1 columns and the
    y term H - 1 rows; each is averaged over its own pixels and the batch, and the two means are added
    (as in Godard et al. 2017 and monodepth2). The image gradient is averaged over channels before the
    exponential.

    Args:
        disparity: (B, 1, H, W) disparity, fraction of image width.
        image: (B, C, H, W) image at the disparity's resolution, values in [0, 1].
        mean_normalize: divide each disparity map by its spatial mean first (monodepth2), which makes the term
            invariant to the disparity's scale. Off by default: the paper uses the plain disparity.
        weights: ``edge_weights(image)`` when already computed.

    Returns:
        Scalar tensor.
    """
    _check_disparity(disparity)
    check_tensor(image, "image")
    if image.dim() != 4 or image.shape[0] != disparity.shape[0] or image.shape[-2:] != disparity.shape[-2:]:
        raise ValueError(
            f"image must have shape (B, C, H, W) = ({disparity.shape[0]}, C, {disparity.shape[2]}, "
            f"{disparity.shape[3]}) to match disparity, got {tuple(image.shape)}"
        )
    if disparity.shape[-2] < 2 or disparity.shape[-1] < 2:
        raise ValueError(f"smoothness needs at least 2x2 pixels, got disparity {tuple(disparity.shape)}")
    if mean_normalize:
        # The small constant only guards an all-zero map; disparities here are positive by construction.
        disparity = disparity / (disparity.mean(dim=(2, 3), keepdim=True) + 1e-7)

    disparity_dx = (disparity[..., :, :-1] - disparity[..., :, 1:]).abs()
    disparity_dy = (disparity[..., :-1, :] - disparity[..., 1:, :]).abs()
    weight_x, weight_y = edge_weights(image) if weights is None else weights
    return (disparity_dx * weight_x).mean() + (disparity_dy * weight_y).mean()


def occlusion_regularization(disparity: Tensor) -> Tensor:
    """Occlusion regularisation ``|d|`` (Eq. 6), averaged over pixels and batch; favours background depths.

    Args:
        disparity: (B, 1, H, W) disparity, fraction of image width.

    Returns:
        Scalar float32 tensor, also under autocast: a float16 mean would make its gradient the loss scale itself
        (times the weight over the levels), which overflows float16 from GradScaler's initial 2^16 on.
    """
    _check_disparity(disparity)
    return disparity.float().abs().mean()
