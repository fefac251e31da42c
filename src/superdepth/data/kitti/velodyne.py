"""Ground-truth depth: velodyne scans projected into a camera (KITTI raw devkit, Geiger et al., IJRR 2013), and
depth-benchmark PNGs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from superdepth.data.kitti.calib import RawCalibration
from superdepth.errors import DataError

__all__ = ["read_depth_png", "read_velodyne_points", "velodyne_to_depth"]


POINT_BYTES = 16  # x, y, z, reflectance: 4 little-endian float32


def read_velodyne_points(path: str | Path) -> np.ndarray:
    """``(N, 4)`` float32 velodyne points ``x, y, z, reflectance`` (x forward, y left, z up, metres) of a ``.bin``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataError: the file is empty or not a whole number of 16-byte points (a truncated or foreign file;
            reading it as float32 would drop the tail silently), or it holds non-finite values. An empty scan is
            an error, not an image without ground truth: the metrics would skip that image without saying so.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"velodyne scan not found: {path}")
    size = path.stat().st_size
    if size == 0 or size % POINT_BYTES:
        raise DataError(
            f"{path}: a velodyne scan is a non-zero multiple of {POINT_BYTES} bytes (4 float32 per point), got "
            f"{size} bytes" + (f" ({size // POINT_BYTES} points and {size % POINT_BYTES} bytes)" if size else "")
        )
    raw = np.fromfile(path, dtype="<f4")
    finite = np.isfinite(raw)
    if not finite.all():
        first = int(np.flatnonzero(~finite)[0])
        raise DataError(
            f"{path}: {int((~finite).sum())} non-finite value(s) in {size} bytes, the first in point {first // 4} "
            f"(value {raw[first]}); velodyne points must be finite"
        )
    return raw.astype(np.float32, copy=False).reshape(-1, 4)


def velodyne_to_depth(calib: RawCalibration, points: np.ndarray, camera: int = 2, vel_depth: bool = True) -> np.ndarray:
    """Sparse depth map of a velodyne scan in ``camera``'s rectified image, the standard KITTI GT export.

    ``P = P_rect_0c @ R_rect_00 @ [R | T]_velo_to_cam``; points behind the sensor (velodyne x < 0) are dropped;
    pixel = ``round(u) - 1``, ``round(v) - 1`` (the MATLAB convention the standard tools keep); only pixels inside
    ``S_rect_0c`` are kept; where several points land on one pixel the nearest wins.

    Args:
        calib: the recording date's calibration.
        points: ``(N, 3)`` or ``(N, 4)`` velodyne points, metres.
        camera: 2 (left colour) or 3 (right colour).
        vel_depth: ``True`` (the standard Eigen export): depth is the point's velodyne x; ``False``: its
            camera-frame z (the two differ by the ~0.27 m velodyne-to-camera offset).

    Returns:
        ``(H, W)`` float32 depth in metres at ``S_rect_0c``'s size, 0 where there is no measurement.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] not in (3, 4):
        raise ValueError(f"points must have shape (N, 3) or (N, 4), got {points.shape}")
    width, height = calib.image_size[camera]
    projection = calib.velo_to_image(camera)

    points = points[points[:, 0] >= 0, :3].astype(np.float64)
    homogeneous = np.concatenate([points, np.ones((len(points), 1))], axis=1)
    image_points = homogeneous @ projection.T  # (N, 3): u*z, v*z, z with z the camera-c depth
    z = image_points[:, 2]
    # x >= 0 does not imply z > 0 for the few returns within the 0.27 m between velodyne and cameras; such a
    # point cannot be projected, and the standard tool's later `depth < 0 -> 0` would only half-handle it.
    in_front = z > 0
    image_points, z, points = image_points[in_front], z[in_front], points[in_front]
    u = np.round(image_points[:, 0] / z) - 1
    v = np.round(image_points[:, 1] / z) - 1
    depth_values = points[:, 0] if vel_depth else z
    inside = (u >= 0) & (v >= 0) & (u < width) & (v < height)
    u, v, depth_values = u[inside].astype(np.int64), v[inside].astype(np.int64), depth_values[inside]

    pixel_index = v * width + u
    # Nearest point per pixel: sort by (pixel, depth) and keep each pixel's first.
    order = np.lexsort((depth_values, pixel_index))
    pixel_index, depth_values = pixel_index[order], depth_values[order]
    first = np.ones(len(pixel_index), dtype=bool)
    first[1:] = pixel_index[1:] != pixel_index[:-1]
    depth = np.zeros(height * width, dtype=np.float32)
    depth[pixel_index[first]] = depth_values[first]
    return depth.reshape(height, width)


def read_depth_png(path: str | Path) -> np.ndarray:
    """``(H, W)`` float32 depth in metres from a KITTI depth-benchmark PNG (uint16 ``depth * 256``, 0 = none)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"depth PNG not found: {path}")
    try:
        with Image.open(path) as image:
            values = np.asarray(image)
    except Exception as error:  # PIL raises several types for corrupt files
        raise OSError(f"cannot read depth PNG {path}: {error}") from error
    if values.ndim != 2 or values.dtype not in (np.uint16, np.int32):
        raise DataError(f"{path}: a depth PNG must be single-channel 16-bit, got shape {values.shape} {values.dtype}")
    return values.astype(np.float32) / 256.0
