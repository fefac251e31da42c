"""The synthetic KITTI-format world, checked with code independent of its renderer.

Calibration is parsed here with plain Python, and stereo, lidar and pose consistency are measured
on the written files: if the renderer, the calibration writer or the pose writer disagreed with
each other, these reconstructions would fail.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from superdepth.data.synthetic import WorldError, ensure_world
from superdepth.data.synthetic.cli import main as synth_main

TINY = dict(drives=3, frames=4, width=160, height=48, seed=0, progress=False)
ODOMETRY_TINY = {**TINY, "frames": 2, "odometry": True, "odometry_frames": 5}
DATE = "2030_01_01"
KITTI_FOCAL_AT_1242 = 721.5377
BASELINE = 0.54


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    return ensure_world(tmp_path_factory.mktemp("synthetic") / "world", **TINY)


@pytest.fixture(scope="module")
def odometry_world(tmp_path_factory) -> Path:
    return ensure_world(tmp_path_factory.mktemp("synthetic") / "odometry_world", **ODOMETRY_TINY)


def parse_calib(path: Path) -> dict[str, np.ndarray]:
    values = {}
    for line in path.read_text().splitlines():
        key, _, rest = line.partition(":")
        try:
            values[key] = np.array([float(x) for x in rest.split()])
        except ValueError:
            pass  # calib_time is a date
    return values


def drives(world: Path) -> list[Path]:
    return sorted((world / "raw" / DATE).glob(f"{DATE}_drive_*_sync"))


def read_rgb(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64) / 255.0


def read_depth(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path), dtype=np.float64) / 256.0


def tree_digest(root: Path) -> dict[str, str]:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def test_calibration_gives_configured_baseline_and_focal_length(world):
    cam = parse_calib(world / "raw" / DATE / "calib_cam_to_cam.txt")
    p2, p3 = cam["P_rect_02"].reshape(3, 4), cam["P_rect_03"].reshape(3, 4)
    assert p2[0, 0] == pytest.approx(KITTI_FOCAL_AT_1242 * 160 / 1242, rel=1e-9)
    assert (p2[0, 3] - p3[0, 3]) / p2[0, 0] == pytest.approx(BASELINE, rel=1e-9)
    assert tuple(cam["S_rect_02"]) == (160.0, 48.0)
    rect = cam["R_rect_00"].reshape(3, 3)
    np.testing.assert_allclose(rect @ rect.T, np.eye(3), atol=1e-9)
    odo = parse_calib(world / "odometry" / "sequences" / "00" / "calib.txt")
    np.testing.assert_allclose(odo["P2"], cam["P_rect_02"])
    np.testing.assert_allclose(odo["P3"], cam["P_rect_03"])
    velo = parse_calib(world / "raw" / DATE / "calib_velo_to_cam.txt")
    tr = np.eye(4)
    tr[:3, :3], tr[:3, 3] = velo["R"].reshape(3, 3), velo["T"]
    rect4 = np.eye(4)
    rect4[:3, :3] = rect
    np.testing.assert_allclose(odo["Tr"].reshape(3, 4), (rect4 @ tr)[:3], atol=1e-9)
    # The lidar sits above and behind the cameras, as in KITTI.
    lidar_in_cam = rect @ tr[:3, 3]  # the lidar origin in rectified camera-0 coordinates (y down, z forward)
    assert lidar_in_cam[2] == pytest.approx(-0.27, abs=0.02) and lidar_in_cam[1] < -0.05


def warp_right_to_left(right: np.ndarray, disparity_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left view sampled from the right image (H, W, C) at x - d (linear interpolation along rows);
    also returns where the sample lies inside the right image."""
    h, w, channels = right.shape
    xs = np.arange(w, dtype=np.float64)
    out = np.zeros_like(right)
    source_x = xs[None, :] - disparity_px
    for row in range(h):
        for c in range(channels):
            out[row, :, c] = np.interp(source_x[row], xs, right[row, :, c])
    return out, source_x >= 0


def test_right_image_warped_by_true_disparity_reconstructs_left(world):
    cam = parse_calib(world / "raw" / DATE / "calib_cam_to_cam.txt")
    p2, p3 = cam["P_rect_02"].reshape(3, 4), cam["P_rect_03"].reshape(3, 4)
    focal, baseline = p2[0, 0], (p2[0, 3] - p3[0, 3]) / p2[0, 0]
    warped_errors, unwarped_errors = [], []
    for drive in drives(world):
        for k in range(4):
            left = read_rgb(drive / "image_02" / "data" / f"{k:010d}.png")
            right = read_rgb(drive / "image_03" / "data" / f"{k:010d}.png")
            depth = read_depth(drive / "proj_depth" / "groundtruth" / "image_02" / f"{k:010d}.png")
            depth_right = read_depth(drive / "proj_depth" / "groundtruth" / "image_03" / f"{k:010d}.png")
            disparity = np.where(depth > 0, focal * baseline / np.maximum(depth, 1e-6), 0.0)
            warped, inside = warp_right_to_left(right, disparity)
            # Pixels hidden from the right camera cannot be reconstructed by any warp: there the right
            # view's depth at the sampled location is nearer than the left depth.
            seen_depth = warp_right_to_left(depth_right[..., None], disparity)[0][..., 0]
            visible = np.abs(seen_depth - depth) < 0.03 * depth
            valid = (depth > 0) & inside & visible
            assert valid.mean() > 0.7
            warped_errors.append(np.abs(warped - left)[valid].mean())
            unwarped_errors.append(np.abs(right - left)[valid].mean())
    assert np.mean(warped_errors) < 0.3 * np.mean(unwarped_errors)


def project_lidar(world: Path, drive: Path, frame: int, pixel_offset: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """REFERENCE.md section 2: P_rect_02 @ R_rect_00 @ [R|T]_velo_to_cam; returns rows, cols, camera z."""
    cam = parse_calib(world / "raw" / DATE / "calib_cam_to_cam.txt")
    velo = parse_calib(world / "raw" / DATE / "calib_velo_to_cam.txt")
    rect = np.eye(4)
    rect[:3, :3] = cam["R_rect_00"].reshape(3, 3)
    tr = np.eye(4)
    tr[:3, :3], tr[:3, 3] = velo["R"].reshape(3, 3), velo["T"]
    proj = cam["P_rect_02"].reshape(3, 4) @ rect @ tr
    points = np.fromfile(drive / "velodyne_points" / "data" / f"{frame:010d}.bin", dtype=np.float32).reshape(-1, 4)
    points = points[points[:, 0] > 0]
    xyz1 = np.concatenate([points[:, :3], np.ones((len(points), 1))], axis=1).astype(np.float64)
    uvz = xyz1 @ proj.T
    z = uvz[:, 2]
    u = np.round(uvz[:, 0] / z).astype(int) - pixel_offset
    v = np.round(uvz[:, 1] / z).astype(int) - pixel_offset
    width, height = cam["S_rect_02"].astype(int)
    keep = (z > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    return v[keep], u[keep], z[keep]


def test_lidar_projected_with_calibration_agrees_with_dense_depth(world):
    """REFERENCE.md section 2 as the standard tools do it, pixel = round(u) - 1: the calibration files are
    written in KITTI's 1-based pixel convention, so this lands on the rendered pixel. Without the -1 the
    same scan is one pixel off, which shows the convention is really exercised."""
    test_drives = json.loads((world / "world.json").read_text())["splits"]["test"]
    medians = {}
    for pixel_offset in (1, 0):
        relative = []
        for name in test_drives:
            drive = world / "raw" / DATE / name
            for k in range(4):
                rows, cols, z = project_lidar(world, drive, k, pixel_offset)
                dense = read_depth(drive / "proj_depth" / "groundtruth" / "image_02" / f"{k:010d}.png")[rows, cols]
                both = dense > 0
                assert both.sum() > 500
                relative.append(np.abs(dense[both] - z[both]) / z[both])
        medians[pixel_offset] = float(np.median(np.concatenate(relative)))
    assert medians[1] < 0.01
    assert medians[0] > 2 * medians[1]


def test_test_split_has_lidar_and_splits_are_disjoint(world):
    splits = {}
    for split in ("train", "val", "test"):
        lines = (world / "splits" / "synthetic" / f"{split}_files.txt").read_text().splitlines()
        assert lines, split
        for line in lines:
            folder, frame, side = line.split()
            assert side == "l" and folder.startswith(f"{DATE}/{DATE}_drive_")
            assert (world / "raw" / folder / "image_02" / "data" / f"{int(frame):010d}.png").exists()
            if split == "test":
                scan = world / "raw" / folder / "velodyne_points" / "data" / f"{int(frame):010d}.bin"
                assert scan.stat().st_size > 0
        splits[split] = {line.split()[0] for line in lines}
    assert not splits["train"] & splits["val"]
    assert not splits["train"] & splits["test"]
    assert not splits["val"] & splits["test"]


def read_poses(path: Path) -> np.ndarray:
    rows = np.loadtxt(path).reshape(-1, 3, 4)
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = rows
    return poses


def test_poses_file_chains_to_the_driven_path(world):
    from superdepth.data.synthetic.path import drive_path
    from superdepth.data.synthetic.rig import make_rig

    rig = make_rig(160, 48)
    for index, drive in enumerate(drives(world)):
        poses = read_poses(world / "odometry" / "poses" / f"{index:02d}.txt")
        np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-9)
        # Chaining the frame-to-frame motions reproduces the generator's trajectory of camera 0 (KITTI's poses
        # are the rectified reference camera's, not the left colour camera's).
        truth = drive_path(0, index, 4) @ rig.vehicle_from_cam0
        chained = [truth[0]]
        for k in range(1, len(poses)):
            chained.append(chained[-1] @ np.linalg.inv(poses[k - 1]) @ poses[k])
        np.testing.assert_allclose(np.array(chained), truth, atol=1e-6)
        steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
        assert np.all((steps > 0.3) & (steps < 1.15))
        assert len((world / "odometry" / "sequences" / f"{index:02d}" / "times.txt").read_text().split()) == 4
        # The odometry images are the raw drive's images.
        assert (world / "odometry" / "sequences" / f"{index:02d}" / "image_2" / "000002.png").read_bytes() == (
            drive / "image_02" / "data" / "0000000002.png").read_bytes()


def temporal_reconstruction_ratio(world: Path, index: int, frame: int, motion_sign: int) -> float:
    """L1 of frame `frame` reconstructed from frame + 1 (depth of `frame`, motion from the poses
    file, inverted if motion_sign < 0) over the L1 without warping, on pixels frame + 1 still sees."""
    cam = parse_calib(world / "raw" / DATE / "calib_cam_to_cam.txt")
    # The files' principal point is 1-based (KITTI's convention, REFERENCE.md section 2); pixels here are 0-based.
    K = cam["P_rect_02"].reshape(3, 4)[:, :3] - np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    drive = drives(world)[index]
    # poses/XX.txt is camera 0's trajectory; camera 2 sits at t_2 = P_rect_02[0, 3] / fx along camera 0's x.
    cam0_from_cam2 = np.eye(4)
    cam0_from_cam2[0, 3] = -cam["P_rect_02"][3] / cam["P_rect_02"][0]
    poses = read_poses(world / "odometry" / "poses" / f"{index:02d}.txt") @ cam0_from_cam2
    target = read_rgb(drive / "image_02" / "data" / f"{frame:010d}.png")
    source = read_rgb(drive / "image_02" / "data" / f"{frame + 1:010d}.png")
    depth = read_depth(drive / "proj_depth" / "groundtruth" / "image_02" / f"{frame:010d}.png")
    source_depth = read_depth(drive / "proj_depth" / "groundtruth" / "image_02" / f"{frame + 1:010d}.png")
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((h, w))], -1)
    motion = np.linalg.inv(poses[frame + 1]) @ poses[frame]  # frame -> frame + 1 camera coordinates
    if motion_sign < 0:
        motion = np.linalg.inv(motion)
    moved = (rays * depth[..., None]) @ motion[:3, :3].T + motion[:3, 3]
    us = K[0, 0] * moved[..., 0] / moved[..., 2] + K[0, 2]
    vs = K[1, 1] * moved[..., 1] / moved[..., 2] + K[1, 2]
    valid = (depth > 0) & (us >= 0) & (us <= w - 1) & (vs >= 0) & (vs <= h - 1)
    nearest = source_depth[np.round(np.clip(vs, 0, h - 1)).astype(int), np.round(np.clip(us, 0, w - 1)).astype(int)]
    valid &= np.abs(nearest - moved[..., 2]) < 0.05 * moved[..., 2]
    u0, v0 = np.floor(us[valid]).astype(int), np.floor(vs[valid]).astype(int)
    u1, v1 = np.minimum(u0 + 1, w - 1), np.minimum(v0 + 1, h - 1)
    a, b = (us[valid] - u0)[:, None], (vs[valid] - v0)[:, None]
    sample = (source[v0, u0] * (1 - a) * (1 - b) + source[v0, u1] * a * (1 - b)
              + source[v1, u0] * (1 - a) * b + source[v1, u1] * a * b)
    return float(np.abs(sample - target[valid]).mean() / np.abs(source[valid] - target[valid]).mean())


def test_poses_and_depth_explain_the_next_frame(world):
    """Backproject frame k with its depth, move it by the poses file, sample frame k+1: far better
    than no warp, and far better than the inverted motion, so poses, depth and images agree."""
    right = [temporal_reconstruction_ratio(world, d, k, +1) for d in range(3) for k in range(3)]
    inverted = [temporal_reconstruction_ratio(world, d, k, -1) for d in range(3) for k in range(3)]
    assert np.mean(right) < 0.75
    assert np.mean(right) < 0.6 * np.mean(inverted)


def test_same_seed_is_byte_identical_and_other_seed_differs(world, tmp_path):
    again = ensure_world(tmp_path / "again", **TINY, workers=2)  # two processes: bytes must not depend on it
    assert tree_digest(again) == tree_digest(world)
    other = ensure_world(tmp_path / "other", **{**TINY, "seed": 1})
    name = f"raw/{DATE}/{DATE}_drive_0001_sync/image_02/data/0000000000.png"
    assert (other / name).read_bytes() != (world / name).read_bytes()
    assert not np.array_equal(read_depth(other / name.replace("image_02/data", "proj_depth/groundtruth/image_02")),
                              read_depth(world / name.replace("image_02/data", "proj_depth/groundtruth/image_02")))


def test_half_written_world_is_completed_not_used(world, tmp_path):
    import shutil

    target = tmp_path / "half"
    shutil.copytree(world, target)
    info = json.loads((target / "world.json").read_text())
    info["complete"] = False
    (target / "world.json").write_text(json.dumps(info))
    drive = target / "raw" / DATE / f"{DATE}_drive_0002_sync"
    (drive / "image_03" / "data" / "0000000001.png").unlink()
    (drive / "velodyne_points" / "data" / ".0000000002.bin.partial").write_bytes(b"truncated")
    ensure_world(target, **TINY)
    assert tree_digest(target) == tree_digest(world)


def test_complete_world_with_a_deleted_file_is_repaired(world, tmp_path):
    import shutil

    target = tmp_path / "damaged"
    shutil.copytree(world, target)
    drive = target / "raw" / DATE / f"{DATE}_drive_0003_sync"
    lost = drive / "proj_depth" / "groundtruth" / "image_02" / "0000000003.png"
    lost.unlink()
    ensure_world(target, **TINY)
    assert lost.read_bytes() == (world / lost.relative_to(target)).read_bytes()


def test_odometry_option_adds_long_drives(odometry_world):
    root = odometry_world
    info = json.loads((root / "world.json").read_text())
    assert info["frames_per_drive"] == [2, 2, 2, 5, 5]
    for sequence in ("03", "04"):
        assert len(read_poses(root / "odometry" / "poses" / f"{sequence}.txt")) == 5
        assert len(list((root / "odometry" / "sequences" / sequence / "image_3").glob("*.png"))) == 5
    split_drives = {line.split()[0] for s in ("train", "val", "test")
                    for line in (root / "splits" / "synthetic" / f"{s}_files.txt").read_text().splitlines()}
    assert f"{DATE}/{DATE}_drive_0004_sync" not in split_drives
    with pytest.raises(WorldError, match="odometry"):
        ensure_world(root, **{**TINY, "frames": 2})


def renderer_poses(drive: int, frames: int, camera: int) -> np.ndarray:
    """(frames, 4, 4) the renderer's camera-`camera` poses of a drive (vehicle path @ camera mount, as render.py
    places its cameras), in KITTI odometry's world frame: the drive's first camera-0 frame."""
    from superdepth.data.synthetic.path import drive_path
    from superdepth.data.synthetic.rig import make_rig

    rig = make_rig(160, 48)
    mount = {0: rig.vehicle_from_cam0, 2: rig.vehicle_from_cam2, 3: rig.vehicle_from_cam3}
    vehicle = drive_path(0, drive, frames)
    return np.linalg.inv(vehicle[0] @ rig.vehicle_from_cam0) @ vehicle @ mount[camera]


def test_odometry_loader_returns_the_rendered_camera_trajectories(odometry_world):
    """poses/XX.txt holds camera 0's poses (KITTI's convention), so the loader's calibration offsets turn it into
    the exact trajectories of the rendered cameras; a file of camera 2's poses would be off by (R - I) t_2."""
    from superdepth.data.kitti.odometry import OdometrySequence

    frames_per_drive = json.loads((odometry_world / "world.json").read_text())["frames_per_drive"]
    for drive, frames in enumerate(frames_per_drive):
        sequence = OdometrySequence(odometry_world / "odometry", drive)
        file_poses = read_poses(odometry_world / "odometry" / "poses" / f"{drive:02d}.txt")
        np.testing.assert_array_equal(sequence.camera_poses(0), file_poses)
        for camera in (0, 2, 3):
            np.testing.assert_allclose(sequence.camera_poses(camera), renderer_poses(drive, frames, camera), atol=1e-9)
        # The drives turn enough for the test to tell: camera 2's relative poses read as camera 0's (generator
        # version 1.1) land 0.1-4 mm away, far outside the tolerance.
        cam2 = renderer_poses(drive, frames, 2)
        as_if_cam2_file = np.linalg.inv(cam2[0]) @ cam2 @ sequence.calibration.camera_to_cam0(2)
        assert np.abs(as_if_cam2_file[:, :3, 3] - cam2[:, :3, 3]).max() > 1e-5


def test_odometry_poses_agree_with_the_raw_oxts_chain(odometry_world):
    """Relative camera-2 motion from poses/XX.txt + calib.txt equals that from OXTS + the raw calibration chain."""
    from superdepth.data.kitti.odometry import OdometrySequence
    from superdepth.data.kitti.raw import RawLayout

    layout = RawLayout(odometry_world / "raw")
    for drive in (3, 4):
        odometry = OdometrySequence(odometry_world / "odometry", drive).camera_poses(2)
        folder = f"{DATE}/{DATE}_drive_{drive + 1:04d}_sync"
        raw = np.stack([layout.camera_to_world(folder, 2, k) for k in range(len(odometry))])
        relative_odometry = np.linalg.inv(odometry[0]) @ odometry
        relative_raw = np.linalg.inv(raw[0]) @ raw
        np.testing.assert_allclose(relative_raw[:, :3, :3], relative_odometry[:, :3, :3], atol=1e-8)
        # OXTS latitude / longitude carry 12 significant digits: ~1e-5 m; a camera-2 poses file is ~1e-3 m off here.
        np.testing.assert_allclose(relative_raw[:, :3, 3], relative_odometry[:, :3, 3], atol=1e-4)


def test_world_of_the_previous_generator_version_is_upgraded_in_place(world, tmp_path):
    """A 1.1 world (same frames, camera 2's poses in poses/XX.txt) gets the new pose files without a re-render;
    a world of any other version is rendered again from scratch."""
    import shutil

    from superdepth.data.synthetic import kitti_format

    for version, rerendered in (("1.1", False), ("1.0", True)):
        target = tmp_path / version
        shutil.copytree(world, target)
        info = json.loads((target / "world.json").read_text())
        info["spec"]["generator_version"] = version
        (target / "world.json").write_text(json.dumps(info))
        for drive in range(3):
            cam2 = renderer_poses(drive, 4, 2)
            old_poses = kitti_format.poses_text(np.linalg.inv(cam2[0]) @ cam2)
            (target / "odometry" / "poses" / f"{drive:02d}.txt").write_text(old_poses)
        image = target / "raw" / DATE / f"{DATE}_drive_0001_sync" / "image_02" / "data" / "0000000000.png"
        before = image.stat().st_ino
        ensure_world(target, **TINY)
        assert tree_digest(target) == tree_digest(world)
        assert (image.stat().st_ino != before) == rerendered


def test_oxts_positions_follow_the_poses(world):
    """OXTS lat/lon/alt through KITTI's Mercator convention give the same displacements as the poses."""
    drive = drives(world)[0]
    packets = np.array([np.loadtxt(drive / "oxts" / "data" / f"{k:010d}.txt") for k in range(4)])
    assert packets.shape == (4, 30)
    earth = 6378137.0
    scale = np.cos(np.deg2rad(packets[0, 0]))
    east = scale * np.deg2rad(packets[:, 1]) * earth
    north = scale * earth * np.log(np.tan(np.deg2rad(90.0 + packets[:, 0]) / 2))
    oxts_steps = np.linalg.norm(np.diff(np.stack([east, north, packets[:, 2]], 1), axis=0), axis=1)
    # The IMU's own trajectory, from the camera poses and the calibration chain camera <- velo <- IMU.
    cam = parse_calib(world / "raw" / DATE / "calib_cam_to_cam.txt")
    velo = parse_calib(world / "raw" / DATE / "calib_velo_to_cam.txt")
    imu = parse_calib(world / "raw" / DATE / "calib_imu_to_velo.txt")
    chain = np.eye(4)
    for calib in (imu, velo):
        step = np.eye(4)
        step[:3, :3], step[:3, 3] = calib["R"].reshape(3, 3), calib["T"]
        chain = step @ chain
    rect = np.eye(4)
    rect[:3, :3] = cam["R_rect_00"].reshape(3, 3)
    imu_poses = read_poses(world / "odometry" / "poses" / "00.txt") @ rect @ chain  # the file is camera 0's
    pose_steps = np.linalg.norm(np.diff(imu_poses[:, :3, 3], axis=0), axis=1)
    np.testing.assert_allclose(oxts_steps, pose_steps, atol=2e-3)


def test_refuses_foreign_folder_and_mismatched_world(world, tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    with pytest.raises(WorldError, match="not empty"):
        ensure_world(foreign, **TINY)
    with pytest.raises(WorldError, match="width=160.*width=320"):
        ensure_world(world, **{**TINY, "width": 320})
    with pytest.raises(ValueError, match="drives"):
        ensure_world(tmp_path / "bad", **{**TINY, "drives": 2})


def thin_foreground_columns(depth: np.ndarray, max_width: int) -> set[int]:
    """Columns starting a horizontal run of 1..max_width pixels whose depth is less than 1/1.5 of
    the depth on both sides (a thin object in front of a farther background; sky counts as far)."""
    d = np.where(depth > 0, depth, np.inf)
    w_total = d.shape[1]
    columns: set[int] = set()
    for width in range(1, max_width + 1):
        inner = np.max(np.stack([d[:, 1 + i : w_total - width + i] for i in range(width)]), axis=0)
        left, right = d[:, : w_total - width - 1], d[:, width + 1 :]
        thin = np.isfinite(inner) & (left > 1.5 * inner) & (right > 1.5 * inner)
        columns |= {int(c) + 1 for c in np.nonzero(thin)[1]}
    return columns


def test_thin_structures_in_the_test_split_at_default_size():
    """Poles and sign posts at most 3 px wide exist in the first test-split frame rendered at the
    default 640x192 (the frame the world writes, rendered here without writing)."""
    from superdepth.data.synthetic.render import DriveScene, render_camera
    from superdepth.data.synthetic.rig import make_rig
    from superdepth.data.synthetic.world import WorldSpec, drive_path

    spec = WorldSpec()
    test_drive = spec.split_drives()["test"][0]
    poses = drive_path(spec.seed, test_drive, spec.frames)
    scene = DriveScene.build(spec.seed, poses)
    rig = make_rig(spec.width, spec.height)
    depth = render_camera(scene, scene.near(poses[0][:3, 3], 270.0), rig, poses[0] @ rig.vehicle_from_cam2).depth
    assert len(thin_foreground_columns(depth, max_width=3)) >= 3
    # The detector itself: a 2 px post in front of a wall is found, a 6 px one is not.
    wall = np.full((4, 40), 20.0)
    wall[:, 10:12] = 5.0
    wall[:, 25:31] = 5.0
    assert thin_foreground_columns(wall, max_width=3) == {10}


def test_cli_renders_and_rejects_bad_arguments(tmp_path, capsys):
    assert synth_main(["--out", str(tmp_path / "cli"), "--drives", "3", "--frames", "1", "--width", "32",
                       "--height", "16", "--no-progress"]) == 0
    assert (tmp_path / "cli" / "world.json").exists()
    with pytest.raises(SystemExit):
        synth_main(["--out", str(tmp_path / "cli2"), "--width", "-4"])
    assert "width" in capsys.readouterr().err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    assert synth_main(["--out", str(tmp_path / "full"), "--no-progress"]) == 2
    assert "not empty" in capsys.readouterr().err


def test_long_drive_is_smooth_turns_at_junctions_and_extends_short_ones():
    from superdepth.data.synthetic.path import drive_path

    poses = drive_path(0, 5, 1200)  # the default odometry drive length
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    assert steps.sum() > 900.0 and steps.min() > 0.3 and steps.max() < 1.15
    yaw = np.unwrap(np.arctan2(poses[:, 1, 0], poses[:, 0, 0]))
    assert np.abs(np.diff(yaw)).max() < np.deg2rad(7.0)  # smooth, even through junction turns
    assert np.ptp(yaw) > np.deg2rad(80.0)  # and there are junction turns
    pitch = np.arcsin(-poses[:, 2, 0])
    roll = np.arctan2(poses[:, 2, 1], poses[:, 2, 2])
    assert 0 < np.abs(pitch).max() < np.deg2rad(1.5) and 0 < np.abs(roll).max() < np.deg2rad(1.5)
    np.testing.assert_array_equal(drive_path(0, 5, 30), poses[:30])
