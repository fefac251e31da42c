"""Differentiable image warps: horizontal stereo warp by disparity, and view synthesis from depth + pose.

Both warps sample bilinearly with ``grid_sample(align_corners=False)`` (pixel centres at integers, the image
spans ``[-0.5, W - 0.5]``) and are differentiable in every tensor argument.

Precision: the sampling grid and the sampling always run in at least float32, with autocast switched off, and
the results are returned in that dtype (float32, or float64 when an input is float64), never in half
precision. A bfloat16 grid has 8 mantissa bits: at 1024 px width its sample positions are about 1 px off on
average and up to 11 px off, which would corrupt the photometric loss under mixed precision.
"""

from __future__ import annotations

import contextlib

import torch
import torch.nn.functional as F

from superdepth.checks import check_image, check_tensor
from superdepth.geometry.camera import backproject, project

__all__ = ["stereo_warp", "view_warp", "autocast_disabled", "STEREO_DIRECTIONS", "PADDING_MODES"]

STEREO_DIRECTIONS = ("right_to_left", "left_to_right")
PADDING_MODES = ("zeros", "border", "reflection")
# How far (pixels) outside the outermost pixel centres a view_warp sample may land and still count as valid.
FOOTPRINT_SLACK_PX = 1e-3


def autocast_disabled(device: torch.device) -> contextlib.AbstractContextManager:
    """Autocast disabled on ``device`` (a no-op where the device type has no autocast)."""
    if torch.amp.is_autocast_available(device.type):
        return torch.autocast(device_type=device.type, enabled=False)
    return contextlib.nullcontext()


def _compute_dtype(*tensors: torch.Tensor) -> torch.dtype:
    """float64 if any input is float64, else float32."""
    return torch.float64 if any(t.dtype == torch.float64 for t in tensors) else torch.float32


def _check_padding_mode(padding_mode: str) -> None:
    if padding_mode not in PADDING_MODES:
        raise ValueError(f"padding_mode must be one of {PADDING_MODES}, got {padding_mode!r}")


def _normalised_columns(width: int, like: torch.Tensor) -> torch.Tensor:
    """``(W,)`` x coordinate of each pixel centre in grid_sample's [-1, 1] frame (align_corners=False)."""
    return (2.0 * torch.arange(width, dtype=like.dtype, device=like.device) + 1.0) / width - 1.0


def stereo_warp(
    source: torch.Tensor,
    disparity: torch.Tensor,
    direction: str = "right_to_left",
    padding_mode: str = "border",
) -> torch.Tensor:
    """Warp ``source`` horizontally by a disparity map.

    Args:
        source: ``(B, C, H, W)`` image to sample from.
        disparity: ``(B, 1, H, W)`` disparity as a fraction of image width, positive, defined on the output view.
        direction: ``"right_to_left"``: ``out(x, y) = source(x - d * W, y)``, reconstructs the left view from the
            right image with the left view's disparity. ``"left_to_right"``: ``out(x, y) = source(x + d * W, y)``,
            reconstructs the right view from the left image with the right view's disparity.
        padding_mode: grid_sample padding for samples outside ``source``: ``"zeros"``, ``"border"``,
            ``"reflection"``.

    Returns:
        ``(B, C, H, W)`` warped image, float32 (float64 if an input is float64); bilinear, differentiable in
        ``source`` and ``disparity``.
    """
    source = check_image(source, "source", floating=True)
    disparity = check_image(disparity, "disparity", channels=1, floating=True)
    batch, _, height, width = source.shape
    if disparity.shape != (batch, 1, height, width):
        raise ValueError(
            f"disparity must have shape ({batch}, 1, {height}, {width}) to match source, got {tuple(disparity.shape)}"
        )
    if direction not in STEREO_DIRECTIONS:
        raise ValueError(f"direction must be one of {STEREO_DIRECTIONS}, got {direction!r}")
    _check_padding_mode(padding_mode)

    dtype = _compute_dtype(source, disparity)
    with autocast_disabled(source.device):
        source = source.to(dtype)
        disparity = disparity.to(dtype)
        # A shift of d * W pixels is a shift of 2 * d in the [-1, 1] frame, whatever the resolution.
        sign = -1.0 if direction == "right_to_left" else 1.0
        grid_x = _normalised_columns(width, source).view(1, 1, width) + sign * 2.0 * disparity[:, 0]
        rows = (2.0 * torch.arange(height, dtype=dtype, device=source.device) + 1.0) / height - 1.0
        grid_y = rows.view(1, height, 1).expand(batch, height, width)
        grid = torch.stack([grid_x, grid_y], dim=-1)  # (B, H, W, 2)
        return F.grid_sample(source, grid, mode="bilinear", padding_mode=padding_mode, align_corners=False)


def _check_pose_batch(pose: object, batch: int) -> torch.Tensor:
    pose = check_tensor(pose, "T_target_to_source")
    if pose.dim() != 3 or pose.shape[0] != batch or pose.shape[1:] not in ((4, 4), (3, 4)):
        raise ValueError(
            f"T_target_to_source must have shape ({batch}, 4, 4) or ({batch}, 3, 4) to match source, "
            f"got {tuple(pose.shape)}"
        )
    return pose


def view_warp(
    source: torch.Tensor,
    depth: torch.Tensor,
    T_target_to_source: torch.Tensor,
    K: torch.Tensor,
    padding_mode: str = "border",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Synthesise the target view by sampling ``source`` where each target pixel lands in the source camera.

    Each target pixel is back-projected with its depth, moved into the source camera frame by
    ``T_target_to_source``, projected with ``K`` (both views share the intrinsics) and ``source`` is sampled there.

    Args:
        source: ``(B, C, H, W)`` source image.
        depth: ``(B, 1, H, W)`` target-view depth, metres (camera z).
        T_target_to_source: ``(B, 4, 4)`` (or ``(B, 3, 4)``) rigid transform mapping target-camera points to
            source-camera points, translation in metres.
        K: ``(B, 3, 3)`` intrinsics of both views at this resolution, pixels.
        padding_mode: grid_sample padding, ``"zeros"``, ``"border"`` or ``"reflection"``.

    Returns:
        ``warped`` ``(B, C, H, W)`` and ``valid`` ``(B, 1, H, W)`` (0.0 / 1.0): 1 where the point is in front of
        the source camera (z > 1e-6 m) and the whole bilinear footprint of its sample lies inside the source
        image, i.e. it projects into ``[0, W - 1] x [0, H - 1]`` (pixel centres). Both float32 (float64 if an
        input is float64); ``warped`` is differentiable in ``source``, ``depth``, ``T_target_to_source`` and
        ``K``, ``valid`` carries no gradient.

    Why the footprint, not the image span ``[-0.5, W - 0.5]``: a sample in the half-pixel band at the border
    interpolates between the edge pixel and the padding. With zero padding the photometric error of such a
    sample falls as it moves inwards, so its gradient pulls every border sample inwards, towards less
    motion: for a camera driving forward into the next frame (target pixels flow outwards) this made zero
    motion an attractor of Eq. 8 although the loss itself is lowest at the true motion. Counting only samples
    that read real pixels removes the bias; ``padding_mode="border"`` (the default) also keeps the padding
    out of the 3x3 SSIM windows next to the masked pixels.
    """
    source = check_image(source, "source", floating=True)
    depth = check_image(depth, "depth", channels=1, floating=True)
    batch, _, height, width = source.shape
    if depth.shape != (batch, 1, height, width):
        raise ValueError(
            f"depth must have shape ({batch}, 1, {height}, {width}) to match source, got {tuple(depth.shape)}"
        )
    pose = _check_pose_batch(T_target_to_source, batch)
    if not isinstance(K, torch.Tensor):
        raise TypeError(f"K must be a torch.Tensor, got {type(K).__name__}")
    if K.shape != (batch, 3, 3):
        raise ValueError(f"K must have shape ({batch}, 3, 3) to match source, got {tuple(K.shape)}")
    _check_padding_mode(padding_mode)

    min_depth = 1e-6
    dtype = _compute_dtype(source, depth, pose, K)
    with autocast_disabled(source.device):
        source, depth, pose, K = (t.to(dtype) for t in (source, depth, pose, K))
        points = backproject(depth, torch.linalg.inv(K)).reshape(batch, 3, -1)
        moved = pose[:, :3, :3] @ points + pose[:, :3, 3:]
        pixels, z = project(moved.reshape(batch, 3, height, width), K, eps=min_depth)
        u, v = pixels[:, 0], pixels[:, 1]
        # 1e-3 px of slack: an identity warp must keep the edge pixels that K^-1 then K puts at -1e-15.
        lo, hi_u, hi_v = -FOOTPRINT_SLACK_PX, width - 1.0 + FOOTPRINT_SLACK_PX, height - 1.0 + FOOTPRINT_SLACK_PX
        inside = (u >= lo) & (u <= hi_u) & (v >= lo) & (v <= hi_v) & (z[:, 0] > min_depth)
        # Points behind the camera were divided by min_depth and may sit far outside; clamping keeps the
        # sampler's index arithmetic in range and only touches pixels already marked invalid.
        grid = torch.stack([(2.0 * u + 1.0) / width - 1.0, (2.0 * v + 1.0) / height - 1.0], dim=-1).clamp(-2.0, 2.0)
        warped = F.grid_sample(source, grid, mode="bilinear", padding_mode=padding_mode, align_corners=False)
        return warped, inside.unsqueeze(1).to(dtype)
