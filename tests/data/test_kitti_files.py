"""KITTI file formats: calibration, split files and their validation, velodyne ground truth, depth PNGs."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from superdepth.data.kitti.calib import (
    CalibrationError,
    read_calib_file,
    read_odometry_calibration,
    read_raw_calibration,
)
from superdepth.data.kitti.raw import KittiRawDataset
from superdepth.data.kitti.splits import MissingFilesError, read_split_file
from superdepth.data.kitti.velodyne import read_depth_png, velodyne_to_depth

from helpers.kitti_tree import (
    KITTI_BASELINE,
    KITTI_CAM_TO_CAM,
    KITTI_VELO_TO_CAM,
    small_calibration,
    write_raw_tree,
    write_split,
)

DRIVE = "2011_09_26/2011_09_26_drive_0001_sync"


def _kitti_date(tmp_path: Path) -> Path:
    date = tmp_path / "2011_09_26"
    date.mkdir()
    (date / "calib_cam_to_cam.txt").write_text(KITTI_CAM_TO_CAM)
    (date / "calib_velo_to_cam.txt").write_text(KITTI_VELO_TO_CAM)
    return date


def test_raw_calibration_of_real_kitti_text(tmp_path):
    calib = read_raw_calibration(_kitti_date(tmp_path))
    K = calib.intrinsics(2)
    # P_rect is 1-based as the standard tools read it (their round(u) - 1); K is 0-based: principal point - 1.
    assert (
        K[0, 0] == pytest.approx(721.5377) and K[0, 2] == pytest.approx(608.5593) and K[1, 2] == pytest.approx(171.854)
    )
    # Baseline from the projection matrices, t = K_P^-1 P[:, 3] (the z term moves it by 1.4e-5 m here):
    # 0.5327 m for this date, not the nominal 0.54. The pixel convention does not change it.
    K_P = np.array([[721.5377, 0, 609.5593], [0, 721.5377, 172.854], [0, 0, 1.0]])
    t2 = np.linalg.solve(K_P, [4.485728e01, 2.163791e-01, 2.745884e-03])
    t3 = np.linalg.solve(K_P, [-3.395242e02, 2.199936e00, 2.729905e-03])
    assert calib.baseline == pytest.approx(t2[0] - t3[0], rel=1e-9)
    assert calib.baseline == pytest.approx(KITTI_BASELINE, abs=5e-5)
    assert calib.image_size[2] == (1242, 375)
    assert calib.velo_to_cam[2, 3] == pytest.approx(-0.2717806)


def test_odometry_calibration(tmp_path):
    P2 = "7.188560e+02 0 6.071928e+02 4.538225e+01 0 7.188560e+02 1.852157e+02 -1.130887e-01 0 0 1 3.779761e-03"
    P3 = "7.188560e+02 0 6.071928e+02 -3.372877e+02 0 7.188560e+02 1.852157e+02 2.369057e+00 0 0 1 4.915215e-03"
    P0 = "7.188560e+02 0 6.071928e+02 0 0 7.188560e+02 1.852157e+02 0 0 0 1 0"
    text = f"P0: {P0}\nP1: {P0}\nP2: {P2}\nP3: {P3}\nTr: 1 0 0 0 0 1 0 0 0 0 1 0\n"
    path = tmp_path / "calib.txt"
    path.write_text(text)
    calib = read_odometry_calibration(path)
    K = calib.intrinsics(2)
    assert K[0, 0] == pytest.approx(718.856) and K[0, 2] == pytest.approx(606.1928)  # 1-based P, 0-based K
    K_P = np.array([[718.856, 0, 607.1928], [0, 718.856, 185.2157], [0, 0, 1.0]])
    t2 = np.linalg.solve(K_P, [45.38225, -0.1130887, 3.779761e-03])
    t3 = np.linalg.solve(K_P, [-337.2877, 2.369057, 4.915215e-03])
    assert calib.baseline == pytest.approx(t2[0] - t3[0], rel=1e-9)
    assert calib.baseline == pytest.approx(0.533, abs=1e-3)
    # Points of camera 2 map to camera 0 by subtracting camera 2's offset t2 (P2 = K [I | t2]).
    np.testing.assert_allclose(calib.camera_to_cam0(2)[:3, 3], -t2, rtol=1e-9)


def test_calibration_errors_name_the_file(tmp_path):
    date = _kitti_date(tmp_path)
    (date / "calib_cam_to_cam.txt").write_text(KITTI_CAM_TO_CAM.replace("P_rect_03", "P_rect_13"))
    with pytest.raises(CalibrationError, match=r"calib_cam_to_cam.txt.*P_rect_03"):
        read_raw_calibration(date)
    bad = tmp_path / "bad.txt"
    bad.write_text("P0: 1 2 3\nthis line has no separator\n")
    with pytest.raises(CalibrationError, match=r"bad.txt:2"):
        read_calib_file(bad)


def test_split_formats(tmp_path):
    raw = write_split(
        tmp_path / "raw.txt", [f"{DRIVE} 0000000473 r", "", f"{DRIVE} 12 l", "2011_09_26/2011_09_26_drive_0002_sync 5"]
    )
    entries = read_split_file(raw)
    assert [(e.frame, e.side, e.camera, e.line_number) for e in entries] == [
        (473, "r", 3, 1),
        (12, "l", 2, 3),
        (5, "l", 2, 4),
    ]
    assert entries[0].date == "2011_09_26" and entries[0].folder == DRIVE
    godard = write_split(
        tmp_path / "godard.txt",
        [f"{DRIVE}/image_02/data/0000000069.jpg {DRIVE}/image_03/data/0000000069.jpg", f"{DRIVE}/image_03/data/7.png"],
    )
    assert [(e.folder, e.frame, e.side) for e in read_split_file(godard)] == [(DRIVE, 69, "l"), (DRIVE, 7, "r")]
    odometry = read_split_file(write_split(tmp_path / "odo.txt", ["9 0 l", "10 000017 r"]), layout="odometry")
    assert [(e.folder, e.frame, e.side) for e in odometry] == [("09", 0, "l"), ("10", 17, "r")]
    with pytest.raises(ValueError, match=r"bad.txt:2: side"):
        read_split_file(write_split(tmp_path / "bad.txt", [f"{DRIVE} 1 l", f"{DRIVE} 1 x"]))
    with pytest.raises(ValueError, match=r"bad2.txt:1: frame index"):
        read_split_file(write_split(tmp_path / "bad2.txt", [f"{DRIVE} -1 l"]))


def test_split_validation_reports_all_missing_files_with_lines(tmp_path):
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 3})
    (root / DRIVE / "image_03" / "data" / "0000000001.png").unlink()
    split = write_split(
        tmp_path / "split.txt",
        [
            f"{DRIVE} 0 l",
            f"{DRIVE} 1 l",  # right image missing
            f"{DRIVE} 7 l",  # both images missing
            "2011_09_26/2011_09_26_drive_0099_sync 2 l",  # whole drive missing
            "2011_09_26/2011_09_26_drive_0099_sync 3 l",
        ],
    )
    with pytest.raises(MissingFilesError) as info:
        KittiRawDataset(root, split, height=8, width=24)
    message = str(info.value)
    assert "line 2: " in message and "image_03/data/0000000001.png" in message
    assert (
        "line 3: " in message
        and "image_02/data/0000000007.png" in message
        and "image_03/data/0000000007.png" in message
    )
    assert "lines 4-5: folder" in message and "drive_0099_sync" in message
    assert "line 1:" not in message
    assert "Using KITTI" in message
    assert len(info.value.missing) == 5  # 1 + 2 files, 2 lines of a missing folder


def test_corrupt_image_names_the_file(tmp_path):
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 2})
    corrupt = root / DRIVE / "image_02" / "data" / "0000000001.png"
    corrupt.write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    dataset = KittiRawDataset(
        root, write_split(tmp_path / "s.txt", [f"{DRIVE} 0 l", f"{DRIVE} 1 l"]), height=8, width=24
    )
    dataset[0]
    with pytest.raises(OSError, match="0000000001.png"):
        dataset[1]


def _reference_velodyne_to_depth(calib, points, camera, vel_depth):
    """The loop-and-Counter implementation of the standard export, as a reference."""
    width, height = calib.image_size[camera]
    P = calib.velo_to_image(camera)
    velo = points[points[:, 0] >= 0, :3]
    velo = np.hstack([velo, np.ones((len(velo), 1))])
    im = (P @ velo.T).T
    im[:, :2] /= im[:, 2:3]
    if vel_depth:
        im[:, 2] = velo[:, 0]
    im[:, :2] = np.round(im[:, :2]) - 1
    keep = (im[:, 0] >= 0) & (im[:, 1] >= 0) & (im[:, 0] < width) & (im[:, 1] < height)
    im = im[keep]
    depth = np.zeros((height, width))
    depth[im[:, 1].astype(int), im[:, 0].astype(int)] = im[:, 2]
    inds = im[:, 1].astype(int) * width + im[:, 0].astype(int)
    for dd in [i for i, c in Counter(inds).items() if c > 1]:
        pts = np.where(inds == dd)[0]
        depth[int(im[pts[0], 1]), int(im[pts[0], 0])] = im[pts, 2].min()
    depth[depth < 0] = 0
    return depth


@pytest.mark.parametrize("vel_depth", [True, False])
@pytest.mark.parametrize("camera", [2, 3])
def test_velodyne_to_depth_matches_reference_on_kitti_calibration(tmp_path, camera, vel_depth):
    calib = read_raw_calibration(_kitti_date(tmp_path))
    rng = np.random.default_rng(1)
    # A scan-like cloud in front of the car (x 2-60 m), many points sharing pixels, some behind the sensor.
    points = np.column_stack(
        [rng.uniform(-5, 60, 20000), rng.uniform(-20, 20, 20000), rng.uniform(-2, 2, 20000), rng.random(20000)]
    ).astype(np.float32)
    points = points[(points[:, 0] < 0) | (points[:, 0] > 2)]
    depth = velodyne_to_depth(calib, points, camera=camera, vel_depth=vel_depth)
    assert depth.shape == (375, 1242) and depth.dtype == np.float32
    np.testing.assert_allclose(depth, _reference_velodyne_to_depth(calib, points, camera, vel_depth), rtol=1e-6)
    assert (depth > 0).sum() > 1000


def test_velodyne_to_depth_known_answer(tmp_path):
    date = tmp_path / "2011_09_26"
    date.mkdir()
    cam, velo = small_calibration(width=41, height=21, focal=40.0, baseline=0.54)
    (date / "calib_cam_to_cam.txt").write_text(cam)
    (date / "calib_velo_to_cam.txt").write_text(velo)
    calib = read_raw_calibration(date)
    # Velodyne 0.27 m behind camera 0, camera 2 0.06 m right of camera 0, cx = 20, cy = 10 (0-based; the
    # file's P has 21, 11), so round(u) - 1 lands on the 0-based pixel.
    points = np.array(
        [
            [10.0, 0.0, 0.0, 0],  # camera-2 z 9.73, u = 21 + 40 * 0.06 / 9.73 = 21.25 -> pixel 20
            [30.0, 0.0, 0.0, 0],  # same pixel, farther: loses
            [-10.0, 0.0, 0.0, 0],  # behind the sensor: dropped
            [10.27, 10.27, 0.0, 0],  # u = 20 + 40 * (-10.27 + 0.06) / 10 far left: outside
        ]
    )
    depth = velodyne_to_depth(calib, points, camera=2, vel_depth=True)
    assert depth.shape == (21, 41)
    assert np.count_nonzero(depth) == 1 and depth[10, 20] == pytest.approx(10.0)
    assert velodyne_to_depth(calib, points, camera=2, vel_depth=False)[10, 20] == pytest.approx(9.73)


def test_depth_png_is_uint16_over_256(tmp_path):
    depth = np.array([[0, 256 * 10, 65535]], dtype=np.uint16)
    Image.fromarray(depth).save(tmp_path / "d.png")
    np.testing.assert_allclose(read_depth_png(tmp_path / "d.png"), [[0.0, 10.0, 65535 / 256]])
    Image.fromarray(np.zeros((2, 2, 3), np.uint8)).save(tmp_path / "rgb.png")
    with pytest.raises(ValueError, match="rgb.png"):
        read_depth_png(tmp_path / "rgb.png")
