"""Depth evaluation on the KITTI Eigen protocol (Eigen et al., NIPS 2014; Garg et al., ECCV 2016 crop).

Per-image errors on the valid pixels, the Garg / Eigen crops, the disparity-to-depth step of the protocol,
the per-image scale alignments of monocular predictions (median, least squares), and `DepthMetrics`, a
torchmetrics `Metric` that averages the per-image errors over images and synchronises across processes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from superdepth.checks import check_shape
from superdepth.geometry.camera import disparity_to_depth

ArrayLike = np.ndarray | torch.Tensor

DEPTH_ERROR_NAMES: tuple[str, ...] = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
CROP_NAMES: tuple[str | None, ...] = ("garg", "eigen", None)
# Per-image alignment of an up-to-scale prediction to the GT on the valid pixels, before the clamp.
ALIGNMENT_NAMES: tuple[str, ...] = ("none", "median", "lsq_scale", "lsq_scale_shift")

# Fractions of (height, height, width, width) as in the reference evaluation code; the pixel bounds are
# these times the GT size, truncated to int (the reference code casts with astype(np.int32)).
_GARG_CROP_FRACTIONS = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
_EIGEN_CROP_FRACTIONS = (0.3324324, 0.91351351, 0.0359477, 0.96405229)


def _as_float64_tensor(values: ArrayLike, name: str) -> torch.Tensor:
    if isinstance(values, np.ndarray):
        return torch.from_numpy(np.asarray(values, dtype=np.float64))
    if isinstance(values, torch.Tensor):
        return values.detach().to(torch.float64)
    raise TypeError(f"{name} must be a numpy array or a torch tensor, got {type(values).__name__}")


def _depth_error_tensors(gt: torch.Tensor, pred: torch.Tensor) -> torch.Tensor:
    """The seven errors of `DEPTH_ERROR_NAMES`, stacked as a (7,) tensor; inputs already validated."""
    thresh = torch.maximum(gt / pred, pred / gt)
    a1 = (thresh < 1.25).to(gt.dtype).mean()
    a2 = (thresh < 1.25**2).to(gt.dtype).mean()
    a3 = (thresh < 1.25**3).to(gt.dtype).mean()
    diff = gt - pred
    abs_rel = (diff.abs() / gt).mean()
    sq_rel = (diff**2 / gt).mean()
    rmse = (diff**2).mean().sqrt()
    rmse_log = ((gt.log() - pred.log()) ** 2).mean().sqrt()
    return torch.stack([abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3])


def _validate_valid_pixels(gt: torch.Tensor, pred: torch.Tensor) -> None:
    if gt.ndim != 1 or pred.ndim != 1:
        raise ValueError(
            f"gt and pred must be 1-D arrays of valid pixels, got shapes {tuple(gt.shape)} and {tuple(pred.shape)}"
        )
    if gt.shape != pred.shape:
        raise ValueError(f"gt and pred must have the same shape, got {tuple(gt.shape)} and {tuple(pred.shape)}")
    if gt.numel() == 0:
        raise ValueError("gt and pred are empty: an image needs at least one valid pixel")
    for name, values in (("gt", gt), ("pred", pred)):
        if not torch.isfinite(values).all():
            raise ValueError(f"{name} contains {int((~torch.isfinite(values)).sum())} non-finite values")
        if not (values > 0).all():
            raise ValueError(
                f"{name} must be positive depths in metres, got {int((values <= 0).sum())} values <= 0 "
                f"(min {float(values.min()):g})"
            )


def compute_depth_errors(gt: ArrayLike, pred: ArrayLike) -> dict[str, float]:
    """Depth errors of one image on its valid pixels (Eigen et al., NIPS 2014).

    Args:
        gt: (N,) ground-truth depth in metres, positive and finite (numpy or torch).
        pred: (N,) predicted depth in metres, positive and finite, same length as `gt`.

    Returns:
        Python floats keyed `abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3`, computed in float64.

    Raises:
        ValueError: shapes differ or are not 1-D, input is empty, or values are non-finite or <= 0.
    """
    gt_t = _as_float64_tensor(gt, "gt")
    pred_t = _as_float64_tensor(pred, "pred").to(gt_t.device)
    _validate_valid_pixels(gt_t, pred_t)
    errors = _depth_error_tensors(gt_t, pred_t).tolist()
    return dict(zip(DEPTH_ERROR_NAMES, errors))


def _crop_mask_from_fractions(height: int, width: int, fractions: Sequence[float]) -> torch.Tensor:
    if height <= 0 or width <= 0:
        raise ValueError(f"height and width must be positive, got {height}x{width}")
    top, bottom = int(fractions[0] * height), int(fractions[1] * height)
    left, right = int(fractions[2] * width), int(fractions[3] * width)
    mask = torch.zeros(height, width, dtype=torch.bool)
    mask[top:bottom, left:right] = True
    return mask


def garg_crop_mask(height: int, width: int) -> torch.Tensor:
    """(H, W) bool, True inside the Garg crop; on 375x1242: rows 153:371, cols 44:1197."""
    return _crop_mask_from_fractions(height, width, _GARG_CROP_FRACTIONS)


def eigen_crop_mask(height: int, width: int) -> torch.Tensor:
    """(H, W) bool, True inside the Eigen crop; on 375x1242: rows 124:342, cols 44:1197."""
    return _crop_mask_from_fractions(height, width, _EIGEN_CROP_FRACTIONS)


def crop_mask(name: str | None, height: int, width: int) -> torch.Tensor:
    """(H, W) bool evaluation crop by name: "garg", "eigen", or None (every pixel)."""
    if name is None:
        return torch.ones(height, width, dtype=torch.bool)
    if name == "garg":
        return garg_crop_mask(height, width)
    if name == "eigen":
        return eigen_crop_mask(height, width)
    raise ValueError(f"unknown crop {name!r}; choose one of {list(CROP_NAMES)}")


def _per_image_values(values: float | torch.Tensor, batch: int, name: str, like: torch.Tensor) -> torch.Tensor:
    """A scalar or (B,) camera parameter as a (B, 1, 1, 1) tensor that broadcasts over disparity maps."""
    tensor = torch.as_tensor(values, dtype=like.dtype, device=like.device)
    if tensor.numel() == 1:
        tensor = tensor.reshape(1).expand(batch)
    elif tensor.shape != (batch,):
        raise ValueError(f"{name} must be a scalar or of shape ({batch},), got shape {tuple(tensor.shape)}")
    return tensor.reshape(batch, 1, 1, 1)


def disparity_to_depth_at_gt_resolution(
    disparity: torch.Tensor,
    gt_size: tuple[int, int],
    focal_length_px: float | torch.Tensor,
    baseline_m: float | torch.Tensor,
    disparity_offset: float | torch.Tensor = 0.0,
) -> torch.Tensor:
    """Protocol step 2: resize predicted disparity to the GT size (bilinear), then convert to depth.

    Conversion is z = f * B / ((d + o) * W_gt), with f the focal length in pixels at the GT width.
    For a batch whose GT images differ in size call this once per image (B = 1).

    Args:
        disparity: (B, 1, h, w) disparity as a fraction of image width, non-negative and finite (0 = infinitely
            far: a large finite depth, capped by the protocol's max_depth).
        gt_size: (H, W) of the ground-truth depth map.
        focal_length_px: horizontal focal length in pixels at width W, a scalar or (B,) (per image).
        baseline_m: stereo baseline in metres, a scalar or (B,).
        disparity_offset: ``o``, the views' principal-point difference ``(cx_right - cx_left) / W``, a scalar or
            (B,); 0 for KITTI (:func:`~superdepth.geometry.camera.disparity_to_depth`).

    Returns:
        (B, 1, H, W) depth in metres.
    """
    # The protocol's order (resize the disparity to the GT resolution, then convert with the GT-width focal
    # length) is part of the evaluation, so it lives here; the conversion itself is geometry's.
    check_shape(disparity, "disparity", ("B", 1, "h", "w"))
    if len(gt_size) != 2 or min(int(gt_size[0]), int(gt_size[1])) <= 0:
        raise ValueError(f"gt_size must be (H, W) with positive entries, got {tuple(gt_size)}")
    # Zero disparity is a valid prediction (sky, infinitely far): it converts to a large finite depth that
    # the protocol's clamp to max_depth then caps. Negative or non-finite disparity is a bug upstream.
    if not torch.isfinite(disparity).all() or (disparity < 0).any():
        raise ValueError(
            f"disparity must be non-negative and finite, got min {float(disparity.min()):g}, "
            f"{int((~torch.isfinite(disparity)).sum())} non-finite values"
        )
    height, width = int(gt_size[0]), int(gt_size[1])
    batch = disparity.shape[0]
    disparity_gt = F.interpolate(disparity, size=(height, width), mode="bilinear", align_corners=False)
    focal = _per_image_values(focal_length_px, batch, "focal_length_px", disparity_gt)
    baseline = _per_image_values(baseline_m, batch, "baseline_m", disparity_gt)
    offset = _per_image_values(disparity_offset, batch, "disparity_offset", disparity_gt)
    return disparity_to_depth(
        disparity_gt, focal.reshape(batch), baseline.reshape(batch), width, disparity_offset=offset.reshape(batch)
    )


def _as_image_list(depth: torch.Tensor | Sequence[torch.Tensor], name: str) -> list[torch.Tensor]:
    """(B, 1, H, W), (B, H, W) or a list of (H, W) / (1, H, W) tensors as a list of (H, W) tensors."""
    if isinstance(depth, torch.Tensor):
        if depth.ndim == 4 and depth.shape[1] == 1:
            return list(depth[:, 0])
        if depth.ndim == 3:
            return list(depth)
        raise ValueError(f"{name} must have shape (B, 1, H, W) or (B, H, W), got {tuple(depth.shape)}")
    if isinstance(depth, (list, tuple)):
        images = []
        for index, image in enumerate(depth):
            if not isinstance(image, torch.Tensor):
                raise TypeError(f"{name}[{index}] must be a torch tensor, got {type(image).__name__}")
            if image.ndim == 3 and image.shape[0] == 1:
                image = image[0]
            if image.ndim != 2:
                raise ValueError(f"{name}[{index}] must have shape (H, W) or (1, H, W), got {tuple(image.shape)}")
            images.append(image)
        return images
    raise TypeError(f"{name} must be a tensor or a list of tensors, got {type(depth).__name__}")


def _median(values: torch.Tensor) -> torch.Tensor:
    # torch.median returns the lower middle element for even counts; the reference uses np.median (their mean).
    ordered = values.sort().values
    count = ordered.numel()
    return 0.5 * (ordered[(count - 1) // 2] + ordered[count // 2])


def _lsq_scale_shift_inverse_depth(
    pred_valid: torch.Tensor, gt_valid: torch.Tensor, with_shift: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """Least-squares (s, t) with s / pred + t ~ 1 / gt on (N,) valid pixels (t = 0 when not `with_shift`).

    The alignment of Ranftl et al., "Towards Robust Monocular Depth Estimation: Mixing Datasets for Zero-shot
    Cross-dataset Transfer" (MiDaS), TPAMI 2020: in inverse depth (disparity), where monocular networks predict
    and where far pixels, whose depth errors are the largest, do not dominate the squared error. Closed form of
    the 1- or 2-parameter normal equations.
    """
    x, y = 1.0 / pred_valid, 1.0 / gt_valid
    if not with_shift:
        return (x * y).sum() / (x * x).sum(), torch.zeros((), dtype=x.dtype, device=x.device)
    x_mean, y_mean = x.mean(), y.mean()
    x_var = ((x - x_mean) ** 2).sum()
    # A constant prediction carries no scale: the best fit is then the GT's mean disparity (s = 0).
    if not x_var > 0:
        return torch.zeros((), dtype=x.dtype, device=x.device), y_mean
    scale = ((x - x_mean) * (y - y_mean)).sum() / x_var
    return scale, y_mean - scale * x_mean


class DepthMetrics(Metric):
    """KITTI Eigen-protocol depth metrics, averaged over images (Eigen et al., NIPS 2014).

    Per image: valid mask = gt > min_depth & gt < max_depth & crop (crop taken at the GT size); optional
    alignment of pred to gt on the valid pixels; pred clamped to [min_depth, max_depth]; then
    `compute_depth_errors`. The states are sums (and a concatenated list of scale ratios), so they reduce
    across processes and merge with `merge_state`.

    Alignments (`alignment`, one of `ALIGNMENT_NAMES`; `median_scaling=True` is `alignment="median"`):

    - ``"median"``: pred *= median(gt) / median(pred) (monodepth2, Zhou et al. CVPR 2017);
    - ``"lsq_scale"``: pred /= s, s the least-squares scale of 1 / pred to 1 / gt (inverse depth);
    - ``"lsq_scale_shift"``: pred = 1 / max(s / pred + t, 1 / max_depth), (s, t) the least-squares fit in
      inverse depth of Ranftl et al. (MiDaS, TPAMI 2020), the cap at 1 / max_depth as in their evaluation
      (a shifted disparity may reach 0 or below). Both least-squares fits need pred > 0 on the valid pixels.

    `compute()` returns 0-d float64 tensors: the seven means, `num_images` and `num_skipped` (images
    evaluated / skipped for an empty valid mask), and with "median" or "lsq_scale" `ratio_median` and
    `ratio_std` of the per-image factors applied to pred (population std of the ratios; monodepth2 prints
    std(ratios / median), i.e. ratio_std / ratio_median).

    With `per_image=True` the metric also keeps every image's seven errors: `per_image_errors()` (the means
    hide which images a model fails on).
    """

    is_differentiable = False
    higher_is_better = None
    full_state_update = False

    def __init__(
        self,
        min_depth: float = 1e-3,
        max_depth: float = 80.0,
        crop: str | None = "garg",
        median_scaling: bool = False,
        alignment: str | None = None,
        per_image: bool = False,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if not 0 < min_depth < max_depth:
            raise ValueError(f"need 0 < min_depth < max_depth, got min_depth={min_depth}, max_depth={max_depth}")
        if crop not in CROP_NAMES:
            raise ValueError(f"unknown crop {crop!r}; choose one of {list(CROP_NAMES)}")
        if alignment is None:
            alignment = "median" if median_scaling else "none"
        if alignment not in ALIGNMENT_NAMES:
            raise ValueError(f"unknown alignment {alignment!r}; choose one of {list(ALIGNMENT_NAMES)}")
        if median_scaling and alignment != "median":
            raise ValueError(f"median_scaling=True is alignment='median'; it contradicts alignment={alignment!r}")
        self.min_depth = float(min_depth)
        self.max_depth = float(max_depth)
        self.crop = crop
        self.alignment = alignment
        self.median_scaling = alignment == "median"
        self.add_state(
            "error_sums", default=torch.zeros(len(DEPTH_ERROR_NAMES), dtype=torch.float64), dist_reduce_fx="sum"
        )
        self.add_state("num_images", default=torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")
        self.add_state("num_skipped", default=torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")
        self.add_state("scale_ratios", default=[], dist_reduce_fx="cat")
        self.per_image = bool(per_image)
        if self.per_image:
            self.add_state("image_errors", default=[], dist_reduce_fx="cat")

    def update(
        self,
        pred_depth: torch.Tensor | Sequence[torch.Tensor],
        gt_depth: torch.Tensor | Sequence[torch.Tensor],
    ) -> None:
        """Add a batch of images.

        Args:
            pred_depth: (B, 1, h, w) or (B, h, w) predicted depth in metres, or a list of B (h, w) maps; each
                is resized bilinearly (align_corners=False) to its GT size if it differs. For disparity
                predictions use `disparity_to_depth_at_gt_resolution` first: the protocol resizes disparity,
                not depth. Values <= 0 are clamped to min_depth like any other; non-finite values raise.
            gt_depth: (B, 1, H, W) or (B, H, W) depth in metres with 0 = no measurement, or a list of B
                (H, W) / (1, H, W) maps of different sizes (KITTI raw images differ in size).
        """
        preds = _as_image_list(pred_depth, "pred_depth")
        gts = _as_image_list(gt_depth, "gt_depth")
        if len(preds) != len(gts):
            raise ValueError(f"pred_depth has {len(preds)} images but gt_depth has {len(gts)}")
        for index, (pred, gt) in enumerate(zip(preds, gts)):
            self._update_image(index, pred, gt)

    def _update_image(self, index: int, pred: torch.Tensor, gt: torch.Tensor) -> None:
        device = self.error_sums.device
        pred = pred.detach().to(device=device, dtype=torch.float64)
        gt = gt.detach().to(device=device, dtype=torch.float64)
        if not torch.isfinite(pred).all():
            raise ValueError(
                f"pred_depth of image {index} in the batch has {int((~torch.isfinite(pred)).sum())} non-finite values"
            )
        height, width = gt.shape
        if pred.shape != gt.shape:
            pred = F.interpolate(pred[None, None], size=(height, width), mode="bilinear", align_corners=False)[0, 0]
        # NaN GT fails both comparisons and so counts as "no measurement".
        valid = (gt > self.min_depth) & (gt < self.max_depth) & crop_mask(self.crop, height, width).to(device)
        if not valid.any():
            self.num_skipped += 1
            if self.per_image:
                skipped = torch.full((1, len(DEPTH_ERROR_NAMES)), math.nan, dtype=self.dtype, device=device)
                self.image_errors.append(skipped)
            return
        gt_valid, pred_valid = gt[valid], pred[valid]
        if self.median_scaling:
            pred_median = _median(pred_valid)
            if not pred_median > 0:
                raise ValueError(
                    f"pred_depth of image {index} in the batch has median {float(pred_median):g} on the valid "
                    "pixels; median scaling needs positive depths"
                )
            ratio = _median(gt_valid) / pred_median
            pred_valid = pred_valid * ratio
        elif self.alignment in ("lsq_scale", "lsq_scale_shift"):
            if not (pred_valid > 0).all():
                raise ValueError(
                    f"pred_depth of image {index} in the batch has {int((pred_valid <= 0).sum())} values <= 0 on "
                    f"the valid pixels; alignment={self.alignment!r} fits inverse depth and needs positive depths"
                )
            scale, shift = _lsq_scale_shift_inverse_depth(pred_valid, gt_valid, self.alignment == "lsq_scale_shift")
            if self.alignment == "lsq_scale":
                ratio = 1.0 / scale
                pred_valid = pred_valid * ratio
            else:
                pred_valid = 1.0 / (scale / pred_valid + shift).clamp(min=1.0 / self.max_depth)
        if self.alignment in ("median", "lsq_scale"):
            # Stored in the metric's dtype because torchmetrics pads a rank without ratios with an empty tensor
            # of that dtype when gathering; a float64 ratio on one rank would then mismatch the others.
            self.scale_ratios.append(ratio.reshape(1).to(self.dtype))
        pred_valid = pred_valid.clamp(self.min_depth, self.max_depth)
        errors = _depth_error_tensors(gt_valid, pred_valid)
        self.error_sums += errors
        self.num_images += 1
        if self.per_image:
            # In the metric's dtype (float32 unless set), for the reason given for scale_ratios above.
            self.image_errors.append(errors.reshape(1, -1).to(self.dtype))

    def per_image_errors(self) -> torch.Tensor:
        """``(N, 7)`` float64 (kept in the metric's dtype, float32 by default): the errors (`DEPTH_ERROR_NAMES`
        order) of every image given to `update`, in the order given, a row of NaN for an image skipped for an
        empty valid mask. Across processes the rows of rank 0 come first, then rank 1's, and so on. Needs
        ``per_image=True``."""
        if not self.per_image:
            raise RuntimeError("DepthMetrics(per_image=False) keeps no per-image errors")
        if not self.image_errors:
            return torch.zeros((0, len(DEPTH_ERROR_NAMES)), dtype=torch.float64)
        return dim_zero_cat(self.image_errors).to(torch.float64).reshape(-1, len(DEPTH_ERROR_NAMES))

    def compute(self) -> dict[str, torch.Tensor]:
        """Means over evaluated images; raises RuntimeError if no image had a valid pixel."""
        if int(self.num_images) == 0:
            raise RuntimeError(
                f"DepthMetrics has no evaluated image ({int(self.num_skipped)} skipped for an empty valid mask)"
            )
        means = self.error_sums / self.num_images
        result = {name: means[i] for i, name in enumerate(DEPTH_ERROR_NAMES)}
        # Counts as float64 too, so that every value logs without Lightning's "needs to be floating" cast.
        result["num_images"] = self.num_images.to(torch.float64)
        result["num_skipped"] = self.num_skipped.to(torch.float64)
        if self.alignment in ("median", "lsq_scale"):
            ratios = dim_zero_cat(self.scale_ratios).to(torch.float64)
            result["ratio_median"] = _median(ratios)
            result["ratio_std"] = ratios.std(correction=0)
        return result
