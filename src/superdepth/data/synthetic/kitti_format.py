"""Writers for the KITTI raw and odometry file formats.

Every file is written atomically (a hidden `.partial` sibling, then rename), so a killed run
leaves either a complete file or a `.partial` leftover that the next run removes; never a
truncated file under its real name. Outputs are byte-deterministic functions of their inputs.
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
from PIL import Image

PARTIAL_SUFFIX = ".partial"
PNG_COMPRESS_LEVEL = 3  # 4x faster than 6 for 12 % larger colour PNGs (the sensor noise is incompressible)
CALIB_TIME = "01-Jan-2030 12:00:00"
EARTH_RADIUS_M = 6378137.0
ORIGIN_LAT_DEG, ORIGIN_LON_DEG, ORIGIN_ALT_M = 49.011, 8.4237, 115.0  # a Karlsruhe-like origin

OXTS_FIELDS = (
    "lat lon alt roll pitch yaw vn ve vf vl vu ax ay az af al au wx wy wz wf wl wu "
    "pos_accuracy vel_accuracy navstat numsats posmode velmode orimode"
).split()


def write_bytes_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name("." + path.name + PARTIAL_SUFFIX)
    with open(partial, "wb") as f:
        f.write(data)
    os.replace(partial, path)


def write_text_atomic(path: Path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def png_bytes(array: np.ndarray) -> bytes:
    """PNG of an (H, W, 3) uint8 or (H, W) uint16 array, fixed settings (no timestamps, fixed zlib level)."""
    if array.dtype == np.uint8 and array.ndim == 3 and array.shape[2] == 3:
        image = Image.fromarray(array)
    elif array.dtype == np.uint16 and array.ndim == 2:
        image = Image.fromarray(array)
    else:
        raise ValueError(f"png_bytes expects (H, W, 3) uint8 or (H, W) uint16, got {array.shape} {array.dtype}")
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buffer.getvalue()


def depth_png_bytes(depth_m: np.ndarray) -> bytes:
    """KITTI depth PNG: uint16 depth * 256, 0 = no ground truth. depth_m: (H, W) metres, 0 for none."""
    encoded = np.round(np.asarray(depth_m, dtype=np.float64) * 256.0)
    encoded = np.where((encoded >= 1) & (encoded <= 65535), encoded, 0).astype(np.uint16)
    return png_bytes(encoded)


def velodyne_bytes(points: np.ndarray) -> bytes:
    """KITTI velodyne .bin: float32 x, y, z, reflectance per point, little-endian. points: (N, 4)."""
    if points.ndim != 2 or points.shape[1] != 4:
        raise ValueError(f"velodyne points must be (N, 4), got {points.shape}")
    return np.ascontiguousarray(points, dtype="<f4").tobytes()


def _numbers(values) -> str:
    return " ".join(f"{float(v) + 0.0:.12e}" for v in np.asarray(values, dtype=float).reshape(-1))  # + 0.0: no "-0"


# KITTI's files give 1-based pixel coordinates as the standard tools read them (their round(u) - 1; see
# superdepth.data.kitti.calib). The renderer's pixel centres are 0-based, so every intrinsic and projection
# matrix is written with its principal point moved by +1 px: the lidar projected with the files and the
# standard round(u) - 1 then lands exactly on the rendered pixel, and the loaders' 0-based K is the renderer's.
ZERO_BASED_TO_ONE_BASED = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])


def to_file_pixels(matrix: np.ndarray) -> np.ndarray:
    """A (3, 3) intrinsic or (3, 4) projection matrix from 0-based to KITTI's 1-based pixel coordinates."""
    return ZERO_BASED_TO_ONE_BASED @ np.asarray(matrix, dtype=np.float64)


def cam_to_cam_text(
    width: int,
    height: int,
    K: np.ndarray,
    rect_from_cam0: np.ndarray,
    projections: list[np.ndarray],
    camera_offsets: list[np.ndarray],
) -> str:
    """calib_cam_to_cam.txt. K, projections: 0-based (converted on writing); P_rect_00..03 (3, 4);
    camera_offsets: T_00..T_03 (3,), each camera's translation relative to camera 0 (unrectified), KITTI's sign
    convention."""
    lines = [f"calib_time: {CALIB_TIME}", "corner_dist: 9.950000000000e-02"]
    for cam in range(4):
        lines += [
            f"S_0{cam}: {_numbers([width, height])}",
            f"K_0{cam}: {_numbers(to_file_pixels(K))}",
            f"D_0{cam}: {_numbers(np.zeros(5))}",
            f"R_0{cam}: {_numbers(np.eye(3))}",
            f"T_0{cam}: {_numbers(camera_offsets[cam])}",
            f"S_rect_0{cam}: {_numbers([width, height])}",
            f"R_rect_0{cam}: {_numbers(rect_from_cam0)}",
            f"P_rect_0{cam}: {_numbers(to_file_pixels(projections[cam]))}",
        ]
    return "\n".join(lines) + "\n"


def rigid_text(transform: np.ndarray, with_deltas: bool) -> str:
    """calib_velo_to_cam.txt (with_deltas) or calib_imu_to_velo.txt from a (4, 4) transform."""
    lines = [f"calib_time: {CALIB_TIME}", f"R: {_numbers(transform[:3, :3])}", f"T: {_numbers(transform[:3, 3])}"]
    if with_deltas:
        lines += [f"delta_f: {_numbers([0, 0])}", f"delta_c: {_numbers([0, 0])}"]
    return "\n".join(lines) + "\n"


def odometry_calib_text(projections: list[np.ndarray], rectcam0_from_lidar: np.ndarray) -> str:
    """sequences/XX/calib.txt: P0..P3 (rectified) and Tr (lidar to rectified camera 0)."""
    lines = [f"P{cam}: {_numbers(to_file_pixels(projections[cam]))}" for cam in range(4)]
    lines.append(f"Tr: {_numbers(rectcam0_from_lidar[:3, :4])}")
    return "\n".join(lines) + "\n"


def poses_text(poses: np.ndarray) -> str:
    """poses/XX.txt: one row-major 3x4 [R | t] per line. poses: (N, 4, 4)."""
    return "".join(" ".join(f"{v + 0.0:.12e}" for v in pose[:3, :4].reshape(-1)) + "\n" for pose in poses)


def times_text(n_frames: int, frame_rate_hz: float) -> str:
    return "".join(f"{k / frame_rate_hz:.6e}\n" for k in range(n_frames))


def timestamps_text(n_frames: int, frame_rate_hz: float, offset_s: float = 0.0) -> str:
    """Raw-format timestamps.txt lines such as `2030-01-01 12:00:00.100000000`."""
    lines = []
    for k in range(n_frames):
        total_ns = int(round((k / frame_rate_hz + offset_s) * 1e9))
        seconds, nanos = divmod(total_ns, 1_000_000_000)
        minutes, sec = divmod(seconds, 60)
        hours, minute = divmod(minutes, 60)
        lines.append(f"2030-01-01 {12 + hours:02d}:{minute:02d}:{sec:02d}.{nanos:09d}\n")
    return "".join(lines)


def oxts_lines(imu_poses: np.ndarray, frame_rate_hz: float) -> list[str]:
    """One KITTI OXTS line (30 values) per IMU-to-world pose (N, 4, 4); world x east, y north, z up.

    Positions map to latitude / longitude by KITTI's Mercator convention with the scale of the
    origin latitude; velocities, accelerations (kinematic, without gravity) and angular rates are
    finite differences, expressed in the vehicle frame for the f/l/u and x/y/z fields.
    """
    scale = np.cos(np.deg2rad(ORIGIN_LAT_DEG))
    mx0 = scale * ORIGIN_LON_DEG * np.pi * EARTH_RADIUS_M / 180.0
    my0 = scale * EARTH_RADIUS_M * np.log(np.tan((90.0 + ORIGIN_LAT_DEG) * np.pi / 360.0))
    position = imu_poses[:, :3, 3]
    rotation = imu_poses[:, :3, :3]
    lon = (position[:, 0] + mx0) * 180.0 / (np.pi * EARTH_RADIUS_M * scale)
    lat = 360.0 / np.pi * np.arctan(np.exp((position[:, 1] + my0) / (EARTH_RADIUS_M * scale))) - 90.0
    alt = position[:, 2] + ORIGIN_ALT_M
    yaw = np.arctan2(rotation[:, 1, 0], rotation[:, 0, 0])
    pitch = np.arcsin(np.clip(-rotation[:, 2, 0], -1.0, 1.0))
    roll = np.arctan2(rotation[:, 2, 1], rotation[:, 2, 2])
    dt = 1.0 / frame_rate_hz
    n = len(imu_poses)
    if n > 1:
        velocity = np.gradient(position, dt, axis=0)
        acceleration = np.gradient(velocity, dt, axis=0)
    else:
        velocity = acceleration = np.zeros_like(position)
    v_body = np.einsum("nji,nj->ni", rotation, velocity)
    a_body = np.einsum("nji,nj->ni", rotation, acceleration)
    omega = np.zeros_like(position)
    if n > 1:
        for k in range(n):
            a, b = max(k - 1, 0), min(k + 1, n - 1)
            delta = rotation[a].T @ rotation[b]  # body-frame rotation over (b - a) frames
            skew = 0.5 * (delta - delta.T)
            omega[k] = np.array([skew[2, 1], skew[0, 2], skew[1, 0]]) / ((b - a) * dt)
    lines = []
    for k in range(n):
        values = [
            lat[k],
            lon[k],
            alt[k],
            roll[k],
            pitch[k],
            yaw[k],
            velocity[k, 1],
            velocity[k, 0],
            *v_body[k],
            *a_body[k],
            *a_body[k],
            *omega[k],
            *omega[k],
        ]
        text = " ".join(f"{v:.12g}" for v in values)
        lines.append(text + " 0.05 0.02 4 10 5 5 6\n")
    return lines


OXTS_DATAFORMAT = "".join(f"{name}:\n" for name in OXTS_FIELDS)


def link_or_copy(source: Path, target: Path) -> None:
    """Hard-link `source` to `target` (copy where the filesystem cannot link); replaces `target`."""
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name("." + target.name + PARTIAL_SUFFIX)
    if partial.exists():
        partial.unlink()
    # Re-linking an existing world (an upgrade, a completed render) finds `target` already a link of `source`:
    # rename() of two links of one file does nothing and would leave the `.partial` link behind.
    if target.exists() and os.path.samefile(source, target):
        return
    try:
        os.link(source, partial)
    except OSError:
        shutil.copyfile(source, partial)
    os.replace(partial, target)
