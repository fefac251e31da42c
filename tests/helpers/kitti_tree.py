"""Tiny KITTI-format trees written by the data tests (real file formats, made-up content)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

# Values of the real 2011_09_26 calibration, to test parsing against known numbers.
KITTI_CAM_TO_CAM = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_00: 1.392000e+03 5.120000e+02
K_00: 9.842439e+02 0.000000e+00 6.900000e+02 0.000000e+00 9.808141e+02 2.331966e+02 0.000000e+00 0.000000e+00 1.000000e+00
R_rect_00: 9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 -4.278459e-03 7.402527e-03 4.351614e-03 9.999631e-01
P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
S_rect_02: 1.242000e+03 3.750000e+02
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
S_rect_03: 1.242000e+03 3.750000e+02
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03
"""
KITTI_VELO_TO_CAM = """calib_time: 15-Mar-2012 11:37:16
R: 7.533745e-03 -9.999714e-01 -6.166020e-04 1.480249e-02 7.280733e-04 -9.998902e-01 9.998621e-01 7.523790e-03 1.480755e-02
T: -4.069766e-03 -7.631618e-02 -2.717806e-01
delta_f: 0.000000e+00 0.000000e+00
delta_c: 0.000000e+00 0.000000e+00
"""
KITTI_IMU_TO_VELO = """calib_time: 25-May-2012 16:47:16
R: 9.999976e-01 7.553071e-04 -2.035826e-03 -7.854027e-04 9.998898e-01 -1.482298e-02 2.024406e-03 1.482454e-02 9.998881e-01
T: -8.086759e-01 3.195559e-01 -7.997231e-01
"""
KITTI_BASELINE = (4.485728e01 + 3.395242e02) / 7.215377e02  # from P_rect_02 / P_rect_03 above


# Longitude step of 1.0 m east at 49 N under KITTI's Mercator convention (scale cos(lat), WGS84 radius).
OXTS_LON_STEP_DEG = 1.0 / (np.cos(np.deg2rad(49.0)) * np.pi * 6378137.0 / 180.0)


def _numbers(values) -> str:
    return " ".join(f"{v:.6e}" for v in np.asarray(values, dtype=np.float64).ravel())


def small_calibration(width: int, height: int, focal: float, baseline: float) -> tuple[str, str]:
    """Calibration text for a small rectified rig: camera 2 at +0.06 m, camera 3 at 0.06 - baseline (x, metres)."""
    # Files carry KITTI's 1-based principal point (superdepth.data.kitti.calib): the loaders' K is this
    # 0-based K, the image centre.
    K = np.array([[focal, 0, (width - 1) / 2 + 1], [0, focal, (height - 1) / 2 + 1], [0, 0, 1.0]])
    P2 = K @ np.hstack([np.eye(3), [[0.06], [0], [0]]])
    P3 = K @ np.hstack([np.eye(3), [[0.06 - baseline], [0], [0]]])
    cam = (
        "calib_time: 09-Jan-2012 13:57:47\n"
        f"R_rect_00: {_numbers(np.eye(3))}\n"
        f"P_rect_00: {_numbers(K @ np.hstack([np.eye(3), np.zeros((3, 1))]))}\n"
        f"S_rect_02: {width:.6e} {height:.6e}\nP_rect_02: {_numbers(P2)}\n"
        f"S_rect_03: {width:.6e} {height:.6e}\nP_rect_03: {_numbers(P3)}\n"
    )
    # velodyne x forward, y left, z up -> camera x right, y down, z forward; velodyne 0.27 m behind camera 0.
    R = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0.0]])
    velo = f"calib_time: 15-Mar-2012 11:37:16\nR: {_numbers(R)}\nT: {_numbers([0, 0, -0.27])}\n"
    return cam, velo


def write_image(path: Path, rng: np.random.Generator, width: int, height: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(rng.integers(0, 256, (height, width, 3), dtype=np.uint8)).save(path)


def write_raw_tree(
    root: Path,
    drives: dict[str, int],
    width: int = 48,
    height: int = 16,
    focal: float = 40.0,
    baseline: float = 0.54,
    extension: str = "png",
    oxts: bool = True,
    seed: int = 0,
) -> Path:
    """A raw tree: ``drives`` maps ``<date>/<drive>_sync`` to its number of frames. Returns ``root``."""
    rng = np.random.default_rng(seed)
    cam, velo = small_calibration(width, height, focal, baseline)
    for folder, frames in drives.items():
        date_dir = root / folder.split("/")[0]
        date_dir.mkdir(parents=True, exist_ok=True)
        (date_dir / "calib_cam_to_cam.txt").write_text(cam)
        (date_dir / "calib_velo_to_cam.txt").write_text(velo)
        (date_dir / "calib_imu_to_velo.txt").write_text(KITTI_IMU_TO_VELO)
        drive = root / folder
        for frame in range(frames):
            for camera in (2, 3):
                write_image(drive / f"image_0{camera}" / "data" / f"{frame:010d}.{extension}", rng, width, height)
            points = np.array([[10.0, 0.0, 0.0, 0.5], [20.0, 1.0, 0.5, 0.5]], dtype=np.float32)
            (drive / "velodyne_points" / "data").mkdir(parents=True, exist_ok=True)
            points.tofile(drive / "velodyne_points" / "data" / f"{frame:010d}.bin")
            if oxts:
                (drive / "oxts" / "data").mkdir(parents=True, exist_ok=True)
                # 49.0 N, heading east (yaw 0) and moving east 1.0 m per frame; remaining fields unused.
                packet = [49.0, 8.4 + OXTS_LON_STEP_DEG * frame, 110.0, 0.0, 0.0, 0.0]
                (drive / "oxts" / "data" / f"{frame:010d}.txt").write_text(" ".join(map(str, packet + [0.0] * 24)))
    return root


def write_split(path: Path, lines: list[str]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def write_odometry_tree(
    root: Path, sequences: dict[str, int], width: int = 48, height: int = 16, focal: float = 40.0, step_m: float = 1.0
) -> Path:
    """An odometry tree; camera 0 moves ``step_m`` forward (+z) per frame; poses for every sequence."""
    rng = np.random.default_rng(1)
    K = np.array([[focal, 0, (width - 1) / 2], [0, focal, (height - 1) / 2], [0, 0, 1.0]])
    projections = [K @ np.hstack([np.eye(3), [[x], [0], [0]]]) for x in (0.0, -0.54, 0.06, 0.06 - 0.54)]
    for sequence, frames in sequences.items():
        folder = root / "sequences" / sequence
        for frame in range(frames):
            for camera in (2, 3):
                write_image(folder / f"image_{camera}" / f"{frame:06d}.png", rng, width, height)
        lines = [f"P{i}: {_numbers(P)}" for i, P in enumerate(projections)]
        (folder / "calib.txt").write_text("\n".join(lines + [f"Tr: {_numbers(np.eye(4)[:3])}"]) + "\n")
        (folder / "times.txt").write_text("".join(f"{0.1 * k:.6e}\n" for k in range(frames)))
        (root / "poses").mkdir(parents=True, exist_ok=True)
        poses = [np.hstack([np.eye(3), [[0.0], [0.0], [step_m * k]]]) for k in range(frames)]
        (root / "poses" / f"{sequence}.txt").write_text("".join(_numbers(p) + "\n" for p in poses))
    return root
