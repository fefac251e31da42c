"""Pinhole camera maths: intrinsics under resize and crop, back-projection, projection, disparity <-> depth.

Pixel convention (shared by the whole project): pixel ``(u, v)`` = (column, row), pixel centres at integer
coordinates, an image of width ``W`` spans ``[-0.5, W - 0.5]``; resampling uses ``align_corners=False``.
Intrinsics are ``(B, 3, 3)`` tensors ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
"""

from __future__ import annotations

import torch

from superdepth.checks import check_image, check_number, check_shape, check_tensor

__all__ = [
    "scale_intrinsics",
    "crop_intrinsics",
    "pixel_grid",
    "backproject",
    "project",
    "disparity_to_depth",
    "depth_to_disparity",
]

ScalarOrBatch = float | int | torch.Tensor


def _per_batch(value: ScalarOrBatch, name: str, batch: int, like: torch.Tensor) -> torch.Tensor:
    """A float or a ``(B,)`` / 0-d tensor as a ``(B,)`` tensor with ``like``'s dtype and device."""
    if isinstance(value, torch.Tensor):
        if value.dim() == 0:
            value = value.expand(batch)
        elif value.shape != (batch,):
            raise ValueError(f"{name} must be a float or a tensor of shape ({batch},), got {tuple(value.shape)}")
        return value.to(dtype=like.dtype, device=like.device)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return torch.full((batch,), float(value), dtype=like.dtype, device=like.device)
    raise TypeError(f"{name} must be a float or a torch.Tensor, got {type(value).__name__}")


def scale_intrinsics(K: torch.Tensor, scale_x: ScalarOrBatch, scale_y: ScalarOrBatch) -> torch.Tensor:
    """Intrinsics after resizing the image by ``scale_x = W'/W`` and ``scale_y = H'/H``.

    Under the pixel-centre convention (``align_corners=False``) the image edge ``-0.5`` stays at ``-0.5``, so
    ``fx' = fx * sx`` and ``cx' = (cx + 0.5) * sx - 0.5`` (likewise ``fy``, ``cy`` with ``sy``; the skew scales
    with ``sx``).

    Args:
        K: ``(B, 3, 3)`` intrinsics in pixels of the original image (also accepts ``(..., 3, 3)``).
        scale_x, scale_y: new width / old width and new height / old height; floats or ``(B,)`` tensors.

    Returns:
        ``(B, 3, 3)`` intrinsics in pixels of the resized image (a new tensor; ``K`` is unchanged).
    """
    K = check_shape(K, "K", ("...", 3, 3))
    leading = K.shape[:-2]
    flat = K.reshape(-1, 3, 3)
    batch = flat.shape[0]
    if isinstance(scale_x, torch.Tensor) and scale_x.dim() > 0 and K.dim() != 3:
        raise ValueError(f"tensor scale_x needs K of shape (B, 3, 3), got {tuple(K.shape)}")
    sx = _per_batch(scale_x, "scale_x", batch, flat)
    sy = _per_batch(scale_y, "scale_y", batch, flat)
    zeros = torch.zeros_like(sx)
    ones = torch.ones_like(sx)
    # K' = S @ K with S the pixel-coordinate map u' = sx * u + 0.5 * sx - 0.5 of the resize.
    resize = torch.stack(
        [
            torch.stack([sx, zeros, 0.5 * sx - 0.5], dim=-1),
            torch.stack([zeros, sy, 0.5 * sy - 0.5], dim=-1),
            torch.stack([zeros, zeros, ones], dim=-1),
        ],
        dim=-2,
    )
    return (resize @ flat).reshape(*leading, 3, 3)


def crop_intrinsics(K: torch.Tensor, left: ScalarOrBatch, top: ScalarOrBatch) -> torch.Tensor:
    """Intrinsics after cropping the image so that pixel ``(left, top)`` becomes pixel ``(0, 0)``.

    Args:
        K: ``(B, 3, 3)`` intrinsics in pixels (also accepts ``(..., 3, 3)``).
        left, top: crop offsets in pixels (columns, rows removed at the left / top); floats or ``(B,)`` tensors.

    Returns:
        ``(B, 3, 3)`` intrinsics of the cropped image: ``cx' = cx - left``, ``cy' = cy - top``.
    """
    K = check_shape(K, "K", ("...", 3, 3))
    leading = K.shape[:-2]
    flat = K.reshape(-1, 3, 3)
    batch = flat.shape[0]
    if isinstance(left, torch.Tensor) and left.dim() > 0 and K.dim() != 3:
        raise ValueError(f"tensor left needs K of shape (B, 3, 3), got {tuple(K.shape)}")
    offset = torch.stack([_per_batch(left, "left", batch, flat), _per_batch(top, "top", batch, flat)], dim=-1)  # (B, 2)
    shift = torch.zeros_like(flat)
    shift[:, :2, 2] = offset
    return (flat - shift).reshape(*leading, 3, 3)


def pixel_grid(
    batch: int, height: int, width: int, device: torch.device | str | None = None, dtype: torch.dtype | None = None
) -> torch.Tensor:
    """Pixel-centre coordinates ``(B, 2, H, W)``: channel 0 is ``u`` (column), channel 1 is ``v`` (row), pixels."""
    if batch < 1 or height < 1 or width < 1:
        raise ValueError(f"pixel_grid needs positive batch, height, width, got ({batch}, {height}, {width})")
    dtype = dtype if dtype is not None else torch.get_default_dtype()
    rows = torch.arange(height, device=device, dtype=dtype)
    cols = torch.arange(width, device=device, dtype=dtype)
    v, u = torch.meshgrid(rows, cols, indexing="ij")
    return torch.stack([u, v], dim=0).unsqueeze(0).expand(batch, 2, height, width)


def backproject(depth: torch.Tensor, K_inv: torch.Tensor) -> torch.Tensor:
    """Lift every pixel to a 3-D point in the camera frame.

    Args:
        depth: ``(B, 1, H, W)`` depth along the optical axis (camera z), metres.
        K_inv: ``(B, 3, 3)`` inverse intrinsics.

    Returns:
        ``(B, 3, H, W)`` points ``(X, Y, Z)`` in the camera frame, metres, with ``Z = depth``.
    """
    depth = check_image(depth, "depth", channels=1)
    K_inv = check_shape(K_inv, "K_inv", ("B", 3, 3))
    batch, _, height, width = depth.shape
    if K_inv.shape[0] != batch:
        raise ValueError(f"K_inv must have shape ({batch}, 3, 3) to match depth, got {tuple(K_inv.shape)}")
    grid = pixel_grid(1, height, width, device=depth.device, dtype=depth.dtype).reshape(2, -1)
    homogeneous = torch.cat([grid, torch.ones_like(grid[:1])], dim=0)  # (3, H*W)
    rays = K_inv.to(depth.dtype) @ homogeneous  # (B, 3, H*W)
    return (rays * depth.reshape(batch, 1, -1)).reshape(batch, 3, height, width)


def project(points: torch.Tensor, K: torch.Tensor, eps: float = 1e-6) -> tuple[torch.Tensor, torch.Tensor]:
    """Project camera-frame points onto the image plane.

    Args:
        points: ``(B, 3, H, W)`` points ``(X, Y, Z)`` in the camera frame, metres.
        K: ``(B, 3, 3)`` intrinsics, pixels.
        eps: smallest depth divided by, metres: points with ``Z < eps`` (behind or on the camera plane) are
            divided by ``eps`` so the result stays finite; mask them with the returned ``z``.

    Returns:
        ``pixels`` ``(B, 2, H, W)`` as ``(u, v)`` in pixels, and ``z`` ``(B, 1, H, W)``, the points' camera-frame
        depth in metres (unclamped).
    """
    points = check_image(points, "points", channels=3)
    K = check_shape(K, "K", ("B", 3, 3))
    batch, _, height, width = points.shape
    if K.shape[0] != batch:
        raise ValueError(f"K must have shape ({batch}, 3, 3) to match points, got {tuple(K.shape)}")
    image_plane = K.to(points.dtype) @ points.reshape(batch, 3, -1)  # (B, 3, H*W)
    z = points[:, 2:3]
    pixels = image_plane[:, :2] / image_plane[:, 2:3].clamp(min=eps)
    return pixels.reshape(batch, 2, height, width), z


def _broadcast_calibration(value: ScalarOrBatch, name: str, data: torch.Tensor) -> torch.Tensor | float:
    """A float stays a float; a ``(B,)`` tensor becomes ``(B, 1, 1, 1)`` to broadcast over ``(B, 1, H, W)``."""
    if isinstance(value, torch.Tensor):
        if value.dim() == 0:
            return value.to(dtype=data.dtype, device=data.device)
        if value.dim() != 1 or data.dim() != 4 or value.shape[0] != data.shape[0]:
            raise ValueError(
                f"{name} must be a float or a tensor of shape (B,) with B = {data.shape[0] if data.dim() else '?'} "
                f"matching a (B, 1, H, W) map, got {name} {tuple(value.shape)} and map {tuple(data.shape)}"
            )
        return value.to(dtype=data.dtype, device=data.device).reshape(-1, 1, 1, 1)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    raise TypeError(f"{name} must be a float or a torch.Tensor, got {type(value).__name__}")


def disparity_to_depth(
    disparity: torch.Tensor,
    focal: ScalarOrBatch,
    baseline: ScalarOrBatch,
    width: int | float,
    min_disparity: float = 1e-6,
    disparity_offset: ScalarOrBatch = 0.0,
) -> torch.Tensor:
    """Depth from disparity: ``z = f * B / ((d + o) * W)``.

    Args:
        disparity: the observed shift between the views (``x_left - x_right``) as a fraction of image width,
            e.g. ``(B, 1, H, W)``; any shape when ``focal``, ``baseline`` and ``disparity_offset`` are floats.
        focal: focal length in pixels at image width ``width``; float or ``(B,)`` tensor.
        baseline: stereo baseline, metres; float or ``(B,)`` tensor.
        width: the image width (pixels) at which ``focal`` is given.
        min_disparity: ``d + o`` (fraction of width) is clamped to at least this before dividing, so zero or
            negative disparity gives a large finite depth instead of inf / negative depth.
        disparity_offset: ``o``, the principal points' x-difference ``cx_right - cx_left`` as a fraction of
            width (Middlebury's ``doffs / W``); 0 where both views share one K, as KITTI's rectified cameras do.
            A fraction of width is the same at every resolution. Float or ``(B,)`` tensor.

    Returns:
        depth in metres, same shape as ``disparity``.
    """
    disparity = check_tensor(disparity, "disparity")
    f = _broadcast_calibration(focal, "focal", disparity)
    b = _broadcast_calibration(baseline, "baseline", disparity)
    offset = _broadcast_calibration(disparity_offset, "disparity_offset", disparity)
    width = check_number(width, "width", positive=True, expected="a positive number of pixels")
    return f * b / ((disparity + offset).clamp(min=min_disparity) * width)


def depth_to_disparity(
    depth: torch.Tensor,
    focal: ScalarOrBatch,
    baseline: ScalarOrBatch,
    width: int | float,
    min_depth: float = 1e-6,
    disparity_offset: ScalarOrBatch = 0.0,
) -> torch.Tensor:
    """Disparity from depth: ``d = f * B / (z * W) - o``, a fraction of image width (the inverse of
    :func:`disparity_to_depth`).

    Args:
        depth: depth in metres, e.g. ``(B, 1, H, W)``; any shape when ``focal``, ``baseline`` and
            ``disparity_offset`` are floats.
        focal: focal length in pixels at image width ``width``; float or ``(B,)`` tensor.
        baseline: stereo baseline, metres; float or ``(B,)`` tensor.
        width: the image width (pixels) at which ``focal`` is given.
        min_depth: depth (metres) is clamped to at least this before dividing, so zero depth stays finite.
        disparity_offset: ``o = (cx_right - cx_left) / W``, as in :func:`disparity_to_depth`.

    Returns:
        the observed shift ``x_left - x_right`` as a fraction of image width, same shape as ``depth``.
    """
    depth = check_tensor(depth, "depth")
    f = _broadcast_calibration(focal, "focal", depth)
    b = _broadcast_calibration(baseline, "baseline", depth)
    offset = _broadcast_calibration(disparity_offset, "disparity_offset", depth)
    width = check_number(width, "width", positive=True, expected="a positive number of pixels")
    return f * b / (depth.clamp(min=min_depth) * width) - offset
