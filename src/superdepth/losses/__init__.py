"""superdepth.losses: photometric error, disparity regularisers and the training objectives (Eq. 3, Eq. 8)."""

from __future__ import annotations

from superdepth.losses.objectives import MULTI_VIEW_REDUCTIONS, STEREO_DIRECTIONS, MultiViewLoss, StereoLoss
from superdepth.losses.photometric import SSIM_C1, SSIM_C2, photometric_error, ssim
from superdepth.losses.regularizers import edge_aware_smoothness, occlusion_regularization

__all__ = [
    "MULTI_VIEW_REDUCTIONS",
    "SSIM_C1",
    "SSIM_C2",
    "STEREO_DIRECTIONS",
    "MultiViewLoss",
    "StereoLoss",
    "edge_aware_smoothness",
    "occlusion_regularization",
    "photometric_error",
    "ssim",
]
