"""KITTI calibration files: raw (`calib_cam_to_cam.txt`, `calib_velo_to_cam.txt`) and odometry (`calib.txt`).

Intrinsics and the stereo baseline are derived from the rectified projection matrices. A rectified
``P_rect_0c = K [I | t_c]`` shares ``K`` between cameras; ``t_c = K^-1 P_rect_0c[:, 3]`` is the offset of camera
``c`` from camera 0 in the rectified frame (metres), so the baseline of cameras 2 and 3 is ``|t_2x - t_3x|``
(about 0.54 m in KITTI).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from superdepth.errors import SuperDepthError

__all__ = [
    "CalibrationError",
    "OdometryCalibration",
    "RawCalibration",
    "calib_matrix",
    "camera_offset",
    "read_calib_file",
    "read_odometry_calibration",
    "read_raw_calibration",
    "stereo_baseline",
]

COLOUR_CAMERAS = (2, 3)


class CalibrationError(SuperDepthError, ValueError):
    """A calibration file is malformed or misses an entry; the message names the file (and line)."""


def read_calib_file(path: str | Path) -> dict[str, np.ndarray]:
    """Parse a KITTI ``key: numbers`` calibration file.

    Lines whose value is not numeric (``calib_time: 09-Jan-2012 13:57:47``) are skipped; blank lines too.
    Numeric values must be finite: ``float()`` parses ``nan`` and ``inf``, which would otherwise reach the
    intrinsics and fail much later (at validation) without naming this file.

    Returns:
        ``{key: float64 1-D array}`` in file order.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        CalibrationError: the file is not text (UTF-8), a line has no ``:`` separator, or an entry holds a
            non-finite number (names the file, line and key).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"calibration file not found: {path}")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise CalibrationError(
            f"{path}: not a text calibration file (byte {error.start} is not UTF-8); expected 'key: values' lines"
        ) from None
    entries: dict[str, np.ndarray] = {}
    for line_number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        key, separator, value = line.partition(":")
        if not separator:
            raise CalibrationError(f"{path}:{line_number}: expected 'key: values', got {line.strip()!r}")
        try:
            values = np.array([float(token) for token in value.split()], dtype=np.float64)
        except ValueError:
            continue  # non-numeric entries such as calib_time carry nothing we use
        if not np.isfinite(values).all():
            bad = [token for token, number in zip(value.split(), values) if not np.isfinite(number)]
            raise CalibrationError(
                f"{path}:{line_number}: entry {key.strip()!r} holds non-finite value(s) {', '.join(bad)}; "
                "calibration values must be finite numbers"
            )
        entries[key.strip()] = values
    return entries


def calib_matrix(entries: dict[str, np.ndarray], key: str, shape: tuple[int, int], path: Path) -> np.ndarray:
    """Entry ``key`` of a parsed calibration file (``read_calib_file``) as a matrix of ``shape``; a missing entry
    or a wrong number of values is a ``CalibrationError`` naming the file and key."""
    if key not in entries:
        raise CalibrationError(f"{path}: missing entry {key!r} (found {sorted(entries)})")
    values = entries[key]
    if values.size != shape[0] * shape[1]:
        raise CalibrationError(f"{path}: entry {key!r} must have {shape[0] * shape[1]} numbers, got {values.size}")
    return values.reshape(shape)


def _projection(entries: dict[str, np.ndarray], key: str, path: Path) -> np.ndarray:
    """The ``3 x 4`` projection matrix ``key``; its focal lengths must be positive (else no valid ``K``)."""
    P = calib_matrix(entries, key, (3, 4), path)
    if not (P[0, 0] > 0 and P[1, 1] > 0):
        raise CalibrationError(
            f"{path}: entry {key!r} has focal lengths fx={P[0, 0]:g}, fy={P[1, 1]:g} px; both must be positive"
        )
    return P


def _homogeneous(matrix_3x4: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :] = matrix_3x4
    return out


# KITTI's projection matrices are read as the standard tools read them (the devkit's MATLAB code and its
# Python ports; KITTI raw devkit, Geiger et al., IJRR 2013): they give 1-based pixel coordinates, hence those
# tools' round(u) - 1.
# superdepth's pixel centres are 0-based (grid_sample, align_corners=False), so intrinsics taken from a
# projection matrix move the principal point by -1 px. The synthetic world writes its files the same way.
ONE_BASED_TO_ZERO_BASED = np.array([[1.0, 0.0, -1.0], [0.0, 1.0, -1.0], [0.0, 0.0, 1.0]])


def zero_based_intrinsics(P_rect: np.ndarray) -> np.ndarray:
    """``(3, 3)`` intrinsics with 0-based pixel centres from a KITTI ``3 x 4`` projection matrix (1-based)."""
    return ONE_BASED_TO_ZERO_BASED @ np.asarray(P_rect, dtype=np.float64)[:3, :3]


def camera_offset(P_rect: np.ndarray) -> np.ndarray:
    """``(3,)`` offset ``t`` of a rectified camera from the reference camera, metres: ``P_rect = K [I | t]``."""
    return np.linalg.solve(P_rect[:3, :3], P_rect[:3, 3])


def stereo_baseline(P_left: np.ndarray, P_right: np.ndarray) -> float:
    """Horizontal distance between two rectified cameras, metres, from their ``3 x 4`` projection matrices."""
    return float(abs(camera_offset(P_left)[0] - camera_offset(P_right)[0]))


@dataclass(frozen=True)
class RawCalibration:
    """Calibration of one KITTI raw recording date.

    Attributes:
        P_rect: ``{camera: (3, 4)}`` rectified projection matrices, pixels at the raw image size.
        R_rect_00: ``(3, 3)`` rectifying rotation of camera 0.
        image_size: ``{camera: (width, height)}`` from ``S_rect_0c``, pixels.
        velo_to_cam: ``(4, 4)`` velodyne -> (unrectified) camera 0, metres.
    """

    P_rect: dict[int, np.ndarray]
    R_rect_00: np.ndarray
    image_size: dict[int, tuple[int, int]]
    velo_to_cam: np.ndarray

    def intrinsics(self, camera: int = 2) -> np.ndarray:
        """``(3, 3)`` intrinsics of ``camera`` at the raw image size, pixels, 0-based pixel centres."""
        return zero_based_intrinsics(self.P_rect[_check_camera(camera, self.P_rect)])

    @property
    def baseline(self) -> float:
        """Stereo baseline of the colour pair (cameras 2 and 3), metres."""
        return stereo_baseline(self.P_rect[2], self.P_rect[3])

    def velo_to_image(self, camera: int = 2) -> np.ndarray:
        """``(3, 4)`` projection of homogeneous velodyne points to ``camera``'s rectified image (KITTI raw devkit)."""
        R_rect = np.eye(4)
        R_rect[:3, :3] = self.R_rect_00
        return self.P_rect[_check_camera(camera, self.P_rect)] @ R_rect @ self.velo_to_cam


def _check_camera(camera: int, available: dict[int, np.ndarray]) -> int:
    if camera not in available:
        raise ValueError(f"camera must be one of {sorted(available)}, got {camera!r}")
    return camera


def read_raw_calibration(date_dir: str | Path) -> RawCalibration:
    """Read ``calib_cam_to_cam.txt`` and ``calib_velo_to_cam.txt`` of a raw date folder (``<root>/<date>``)."""
    date_dir = Path(date_dir)
    cam_path = date_dir / "calib_cam_to_cam.txt"
    velo_path = date_dir / "calib_velo_to_cam.txt"
    cam = read_calib_file(cam_path)
    velo = read_calib_file(velo_path)
    P_rect = {c: _projection(cam, f"P_rect_0{c}", cam_path) for c in (0, 1, 2, 3) if f"P_rect_0{c}" in cam}
    for c in COLOUR_CAMERAS:
        if c not in P_rect:
            raise CalibrationError(f"{cam_path}: missing entry 'P_rect_0{c}'")
    image_size = {}
    for c in sorted(set(P_rect) & {int(k[-1]) for k in cam if k.startswith("S_rect_0")} | set(COLOUR_CAMERAS)):
        size = calib_matrix(cam, f"S_rect_0{c}", (1, 2), cam_path)[0]
        image_size[c] = (int(round(size[0])), int(round(size[1])))
        if min(image_size[c]) <= 0:
            raise CalibrationError(f"{cam_path}: entry 'S_rect_0{c}' must be a positive width and height, got {size}")
    velo_to_cam = np.eye(4)
    velo_to_cam[:3, :3] = calib_matrix(velo, "R", (3, 3), velo_path)
    velo_to_cam[:3, 3] = calib_matrix(velo, "T", (3, 1), velo_path)[:, 0]
    return RawCalibration(
        P_rect=P_rect,
        R_rect_00=calib_matrix(cam, "R_rect_00", (3, 3), cam_path),
        image_size=image_size,
        velo_to_cam=velo_to_cam,
    )


@dataclass(frozen=True)
class OdometryCalibration:
    """Calibration of one KITTI odometry sequence (``sequences/XX/calib.txt``).

    ``calib.txt`` gives no image size (unlike the raw ``S_rect_0c``): the loaders take the size of the
    sequence's first image as the size these matrices are valid at (``OdometryLayout.image_size``).

    Attributes:
        P: ``{camera: (3, 4)}`` rectified projection matrices ``P0`` .. ``P3``, pixels.
        velo_to_cam: ``(4, 4)`` velodyne -> rectified camera 0 (``Tr``), metres; identity if absent.
    """

    P: dict[int, np.ndarray]
    velo_to_cam: np.ndarray

    def intrinsics(self, camera: int = 2) -> np.ndarray:
        """``(3, 3)`` intrinsics of ``camera`` at the sequence's image size, pixels, 0-based pixel centres."""
        return zero_based_intrinsics(self.P[_check_camera(camera, self.P)])

    @property
    def baseline(self) -> float:
        """Stereo baseline of the colour pair (cameras 2 and 3), metres."""
        return stereo_baseline(self.P[2], self.P[3])

    def camera_to_cam0(self, camera: int = 2) -> np.ndarray:
        """``(4, 4)`` transform from ``camera``'s frame to camera 0's (the frame of ``poses/XX.txt``)."""
        out = np.eye(4)
        out[:3, 3] = -camera_offset(self.P[_check_camera(camera, self.P)])
        return out


def read_odometry_calibration(path: str | Path) -> OdometryCalibration:
    """Read an odometry ``calib.txt`` (``P0:`` .. ``P3:`` and ``Tr:``, 12 numbers each)."""
    path = Path(path)
    entries = read_calib_file(path)
    P = {c: _projection(entries, f"P{c}", path) for c in range(4) if f"P{c}" in entries}
    for c in COLOUR_CAMERAS:
        if c not in P:
            raise CalibrationError(f"{path}: missing entry 'P{c}'")
    velo_to_cam = _homogeneous(calib_matrix(entries, "Tr", (3, 4), path)) if "Tr" in entries else np.eye(4)
    return OdometryCalibration(P=P, velo_to_cam=velo_to_cam)
