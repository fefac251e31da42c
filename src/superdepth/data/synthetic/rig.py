"""The sensor rig: a rectified colour stereo pair and an HDL-64-like lidar, mounted as in KITTI.

Frames: vehicle (x forward, y left, z up, origin on the ground below the lidar); lidar (same axes);
rectified camera (x right, y down, z forward). All four rectified cameras share one orientation;
camera 0 (the KITTI reference camera) sits 0.06 m right of the left colour camera (image_02) and
the right colour camera (image_03) sits BASELINE_M right of image_02, so that P_rect_02 and
P_rect_03 carry KITTI's translation terms and baseline = (P_rect_02[0,3] - P_rect_03[0,3]) / fx.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .path import _rotation_zyx

KITTI_WIDTH, KITTI_HEIGHT = 1242, 375
KITTI_FX, KITTI_FY = 721.5377, 721.5377
KITTI_CX, KITTI_CY = 609.5593, 172.8540
BASELINE_M = 0.54
CAM2_LEFT_OF_CAM0_M = 0.06
LIDAR_HEIGHT_M = 1.73
CAMERA_HEIGHT_M = 1.65
LIDAR_BEHIND_CAMERA_M = 0.27
LIDAR_ELEVATION_DEG = (2.0, -24.8)
LIDAR_BEAMS = 64
LIDAR_MAX_RANGE_M = 120.0
LIDAR_AZIMUTH_STEP_DEG = 0.1728  # HDL-64E at 10 Hz
# Only the front sector is scanned: it covers the cameras' 81 degree field of view with margin, and
# the rest of a 360 degree scan would triple lidar time and disk for points no camera sees.
LIDAR_SECTOR_DEG = 120.0
IMU_IN_VEHICLE_M = (-0.81, 0.32, 0.93)

# Small mounting rotations (degrees, yaw/pitch/roll) so that no loader can get away with
# assuming axis permutations or identity rectification.
_LIDAR_MOUNT_DEG = (0.35, -0.25, 0.2)
_CAMERA_MOUNT_DEG = (-0.2, 0.3, -0.15)
_RECTIFICATION_DEG = (0.25, -0.15, 0.1)

# Rectified camera axes expressed in the vehicle frame: x right = -y_vehicle, y down = -z, z forward = x.
_CAMERA_AXES_IN_VEHICLE = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _rotation_deg(yaw_pitch_roll: tuple[float, float, float]) -> np.ndarray:
    y, p, r = np.deg2rad(np.array(yaw_pitch_roll))
    return _rotation_zyx(np.array(y), np.array(p), np.array(r))


def _transform(rotation: np.ndarray, translation) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def scaled_intrinsics(width: int, height: int) -> tuple[float, float, float, float]:
    """KITTI's intrinsics resized from 1242x375 to width x height (pixel centres at integers):
    returns (fx, fy, cx, cy) in pixels."""
    sx, sy = width / KITTI_WIDTH, height / KITTI_HEIGHT
    return KITTI_FX * sx, KITTI_FY * sy, (KITTI_CX + 0.5) * sx - 0.5, (KITTI_CY + 0.5) * sy - 0.5


@dataclass(frozen=True)
class Rig:
    """Sensor rig for images of width x height pixels.

    K: (3, 3) rectified intrinsics of every camera; vehicle_from_cam2 / cam3 / cam0 / lidar / imu:
    (4, 4) sensor-to-vehicle transforms; rect_from_cam0: (3, 3) R_rect_00 (unrectified camera 0 to
    rectified); lidar_elevation_deg: (64,) beam elevations, top beam first; lidar_azimuth_deg:
    (A,) azimuths, left to right; lidar_max_range: metres.
    """

    width: int
    height: int
    K: np.ndarray
    vehicle_from_cam0: np.ndarray
    vehicle_from_cam2: np.ndarray
    vehicle_from_cam3: np.ndarray
    vehicle_from_lidar: np.ndarray
    vehicle_from_imu: np.ndarray
    rect_from_cam0: np.ndarray
    lidar_elevation_deg: np.ndarray
    lidar_azimuth_deg: np.ndarray
    lidar_max_range: float

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    def projection(self, camera: int) -> np.ndarray:
        """P_rect_0c (3, 4) for camera c in 0..3 (0, 1 grey, 2, 3 colour, all rectified to camera 0)."""
        if camera not in (0, 1, 2, 3):
            raise ValueError(f"camera must be 0, 1, 2 or 3, got {camera!r}")
        # x offset of the camera centre, in camera 0 coordinates, negated (P = K [I | -c]).
        offset = {0: 0.0, 1: -BASELINE_M, 2: CAM2_LEFT_OF_CAM0_M, 3: CAM2_LEFT_OF_CAM0_M - BASELINE_M}[camera]
        p = np.zeros((3, 4))
        p[:, :3] = self.K
        p[0, 3] = self.K[0, 0] * offset
        return p

    def rectcam0_from_lidar(self) -> np.ndarray:
        """(4, 4) lidar to rectified camera 0 (the odometry calib.txt `Tr`)."""
        return np.linalg.inv(self.vehicle_from_cam0) @ self.vehicle_from_lidar

    def cam0_from_lidar(self) -> np.ndarray:
        """(4, 4) lidar to unrectified camera 0 (calib_velo_to_cam.txt R, T)."""
        unrect = np.eye(4)
        unrect[:3, :3] = self.rect_from_cam0.T
        return unrect @ self.rectcam0_from_lidar()

    def lidar_from_imu(self) -> np.ndarray:
        """(4, 4) IMU to lidar (calib_imu_to_velo.txt R, T)."""
        return np.linalg.inv(self.vehicle_from_lidar) @ self.vehicle_from_imu

    def camera_rays(self) -> np.ndarray:
        """(H, W, 3) ray directions in the rectified camera frame with unit z, so ray length = camera z."""
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        u, v = np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
        return np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1)

    def lidar_rays(self) -> np.ndarray:
        """(64, A, 3) unit ray directions in the lidar frame (x forward, y left, z up)."""
        e = np.deg2rad(self.lidar_elevation_deg)[:, None]
        a = np.deg2rad(self.lidar_azimuth_deg)[None, :]
        return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e) * np.ones_like(a)], axis=-1)


def make_rig(
    width: int,
    height: int,
    lidar_azimuth_step_deg: float = LIDAR_AZIMUTH_STEP_DEG,
    lidar_sector_deg: float = LIDAR_SECTOR_DEG,
) -> Rig:
    """The KITTI-like rig at width x height; the lidar scans `lidar_sector_deg` centred ahead."""
    if width < 8 or height < 8:
        raise ValueError(f"image size must be at least 8x8 pixels, got width={width}, height={height}")
    fx, fy, cx, cy = scaled_intrinsics(width, height)
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    lidar_pos = np.array([0.0, 0.0, LIDAR_HEIGHT_M])
    vehicle_from_lidar = _transform(_rotation_deg(_LIDAR_MOUNT_DEG), lidar_pos)
    cam_rotation = _rotation_deg(_CAMERA_MOUNT_DEG) @ _CAMERA_AXES_IN_VEHICLE
    cam0_pos = np.array([LIDAR_BEHIND_CAMERA_M, 0.0, CAMERA_HEIGHT_M])
    x_right = cam_rotation[:, 0]
    vehicle_from_cam0 = _transform(cam_rotation, cam0_pos)
    vehicle_from_cam2 = _transform(cam_rotation, cam0_pos - CAM2_LEFT_OF_CAM0_M * x_right)
    vehicle_from_cam3 = _transform(cam_rotation, cam0_pos + (BASELINE_M - CAM2_LEFT_OF_CAM0_M) * x_right)
    vehicle_from_imu = _transform(np.eye(3), IMU_IN_VEHICLE_M)
    half = lidar_sector_deg / 2.0
    n_az = int(round(lidar_sector_deg / lidar_azimuth_step_deg))
    azimuth = half - (np.arange(n_az) + 0.5) * (lidar_sector_deg / n_az)
    elevation = np.linspace(LIDAR_ELEVATION_DEG[0], LIDAR_ELEVATION_DEG[1], LIDAR_BEAMS)
    return Rig(
        width=width,
        height=height,
        K=K,
        vehicle_from_cam0=vehicle_from_cam0,
        vehicle_from_cam2=vehicle_from_cam2,
        vehicle_from_cam3=vehicle_from_cam3,
        vehicle_from_lidar=vehicle_from_lidar,
        vehicle_from_imu=vehicle_from_imu,
        rect_from_cam0=_rotation_deg(_RECTIFICATION_DEG),
        lidar_elevation_deg=elevation,
        lidar_azimuth_deg=azimuth,
        lidar_max_range=LIDAR_MAX_RANGE_M,
    )
