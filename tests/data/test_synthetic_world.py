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

from superdepth.cli.synth import main as synth_main
from superdepth.data.synthetic import WorldError, ensure_world

TINY = dict(drives=3, frames=4, width=160, height=48, seed=0, progress=False)
ODOMETRY_TINY = {**TINY, "frames": 2, "odometry": True, "odometry_frames": 5, "odometry_drives": 2}
THREE_LONG_TINY = {**ODOMETRY_TINY, "odometry_drives": 3}
DATE = "2030_01_01"
KITTI_FOCAL_AT_1242 = 721.5377
BASELINE = 0.54


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    return ensure_world(tmp_path_factory.mktemp("synthetic") / "world", **TINY)


@pytest.fixture(scope="module")
def odometry_world(tmp_path_factory) -> Path:
    return ensure_world(tmp_path_factory.mktemp("synthetic") / "odometry_world", **ODOMETRY_TINY)


@pytest.fixture(scope="module")
def three_long_world(tmp_path_factory) -> Path:
    return ensure_world(tmp_path_factory.mktemp("synthetic") / "three_long_world", **THREE_LONG_TINY)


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
    """KITTI raw devkit (Geiger et al., IJRR 2013): P_rect_02 @ R_rect_00 @ [R|T]_velo_to_cam; returns rows, cols,
    camera z."""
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
    """The KITTI raw devkit's projection as the standard tools do it, pixel = round(u) - 1: the calibration files are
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
            drive / "image_02" / "data" / "0000000002.png"
        ).read_bytes()


def temporal_reconstruction_ratio(world: Path, index: int, frame: int, motion_sign: int) -> float:
    """L1 of frame `frame` reconstructed from frame + 1 (depth of `frame`, motion from the poses
    file, inverted if motion_sign < 0) over the L1 without warping, on pixels frame + 1 still sees."""
    cam = parse_calib(world / "raw" / DATE / "calib_cam_to_cam.txt")
    # The files' principal point is 1-based (the KITTI raw devkit's convention); pixels here are 0-based.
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
    sample = (
        source[v0, u0] * (1 - a) * (1 - b)
        + source[v0, u1] * a * (1 - b)
        + source[v1, u0] * (1 - a) * b
        + source[v1, u1] * a * b
    )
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
    assert not np.array_equal(
        read_depth(other / name.replace("image_02/data", "proj_depth/groundtruth/image_02")),
        read_depth(world / name.replace("image_02/data", "proj_depth/groundtruth/image_02")),
    )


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


def test_odometry_option_adds_long_drives(odometry_world, world):
    root = odometry_world
    info = json.loads((root / "world.json").read_text())
    assert info["frames_per_drive"] == [2, 2, 2, 5, 5]
    assert info["spec"]["odometry_drives"] == 2
    assert info["odometry_sequences"] == {f"{d:02d}": f"{DATE}_drive_{d + 1:04d}_sync" for d in range(5)}
    for sequence in ("03", "04"):
        assert len(read_poses(root / "odometry" / "poses" / f"{sequence}.txt")) == 5
        assert len(list((root / "odometry" / "sequences" / sequence / "image_3").glob("*.png"))) == 5
    splits = {
        s: (root / "splits" / "synthetic" / f"{s}_files.txt").read_text().splitlines() for s in ("train", "val", "test")
    }
    # The first long drive is in the train split (every frame with both neighbours), as KITTI's Eigen train split
    # holds odometry sequences' drives; the second is in no split: the held-out odometry test sequence.
    long_train = [line for line in splits["train"] if line.startswith(f"{DATE}/{DATE}_drive_0004_sync ")]
    assert long_train == [f"{DATE}/{DATE}_drive_0004_sync {k} l" for k in (1, 2, 3)]
    assert splits["train"][0] == f"{DATE}/{DATE}_drive_0001_sync 0 l"  # 2-frame depth drives: every frame
    assert not any("drive_0005_sync" in line for lines in splits.values() for line in lines)
    assert info["splits"]["train"] == [f"{DATE}_drive_0001_sync", f"{DATE}_drive_0004_sync"]
    # Without odometry the splits hold the depth drives only (unchanged since generator 1.2), and world.json records
    # no long-drive parameters.
    plain = (world / "splits" / "synthetic" / "train_files.txt").read_text()
    assert plain == "".join(f"{DATE}/{DATE}_drive_0001_sync {k} l\n" for k in (1, 2))
    plain_info = json.loads((world / "world.json").read_text())
    assert "odometry_drives" not in plain_info["spec"] and "odometry_frames" not in plain_info["spec"]
    assert plain_info["frames_per_drive"] == [4, 4, 4] and len(plain_info["odometry_sequences"]) == 3
    with pytest.raises(WorldError, match="odometry"):
        ensure_world(root, **{**TINY, "frames": 2})


def renderer_poses(drive: int, frames: int, camera: int) -> np.ndarray:
    """(frames, 4, 4) the renderer's camera-`camera` poses of a drive (vehicle path @ camera mount, as render.py
    places its cameras), in KITTI odometry's world frame: the drive's first camera-0 frame."""
    from superdepth.data.synthetic.path import vehicle_path
    from superdepth.data.synthetic.rig import make_rig

    rig = make_rig(160, 48)
    mount = {0: rig.vehicle_from_cam0, 2: rig.vehicle_from_cam2, 3: rig.vehicle_from_cam3}
    vehicle = vehicle_path(0, drive, frames, ODOMETRY_TINY["drives"])  # drives 3 and 4 are the long ones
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
    """A world without long drives of 1.2 (the same files) or 1.1 (camera 2's poses in poses/XX.txt) is upgraded
    without a re-render; a world of any other version is rendered again from scratch."""
    import shutil

    from superdepth.data.synthetic import kitti_format

    for version, rerendered in (("1.2", False), ("1.1", False), ("1.0", True)):
        target = tmp_path / version
        shutil.copytree(world, target)
        info = json.loads((target / "world.json").read_text())
        info["spec"]["generator_version"] = version
        (target / "world.json").write_text(json.dumps(info))
        if version == "1.1":
            for drive in range(3):
                cam2 = renderer_poses(drive, 4, 2)
                old_poses = kitti_format.poses_text(np.linalg.inv(cam2[0]) @ cam2)
                (target / "odometry" / "poses" / f"{drive:02d}.txt").write_text(old_poses)
        images = sorted((target / "raw").rglob("*.png"))
        before = [image.stat().st_ino for image in images]
        ensure_world(target, **TINY)
        assert tree_digest(target) == tree_digest(world)
        assert ([image.stat().st_ino for image in images] != before) == rerendered


def test_odometry_world_of_version_1_2_re_renders_only_its_long_drives(odometry_world, tmp_path):
    """1.2's long drives moved ~1 m every frame and were in no split: a 1.2 world with them keeps its depth drives'
    frames (same inodes) and gets the new long drives, odometry files and splits."""
    import shutil

    target = tmp_path / "1.2"
    shutil.copytree(odometry_world, target)
    info = json.loads((target / "world.json").read_text())
    info["spec"]["generator_version"] = "1.2"
    del info["spec"]["odometry_drives"]  # 1.2 had no such parameter: its worlds had 2 long drives
    (target / "world.json").write_text(json.dumps(info))
    # What 1.2 wrote differently: other long-drive frames (and their odometry links, poses), splits without them.
    for drive in (3, 4):
        for path in [
            *(target / "raw" / DATE / f"{DATE}_drive_{drive + 1:04d}_sync").rglob("*.png"),
            *(target / "odometry" / "sequences" / f"{drive:02d}").rglob("*.png"),
        ]:
            path.write_bytes(b"a frame of generator 1.2")
        (target / "odometry" / "poses" / f"{drive:02d}.txt").write_text("1.2\n")
    train = target / "splits" / "synthetic" / "train_files.txt"
    train.write_text("".join(line + "\n" for line in train.read_text().splitlines() if "drive_0004" not in line))
    depth_images = sorted(
        path for d in range(3) for path in (target / "raw" / DATE / f"{DATE}_drive_{d + 1:04d}_sync").rglob("*.png")
    )
    before = [image.stat().st_ino for image in depth_images]
    # Another count of long drives is another world: refused, naming the parameter, and nothing is touched.
    files = tree_digest(target)
    with pytest.raises(WorldError, match="odometry_drives=2.*odometry_drives=3"):
        ensure_world(target, **THREE_LONG_TINY)
    assert tree_digest(target) == files
    ensure_world(target, **ODOMETRY_TINY)
    assert tree_digest(target) == tree_digest(odometry_world)  # so the long drives were rendered again
    assert [image.stat().st_ino for image in depth_images] == before  # and the depth drives were not


def test_odometry_drives_sets_the_number_of_long_drives(three_long_world, odometry_world):
    """odometry_drives=3: three long drives (long_drive_path) after the depth drives, the first two in the raw train
    split, the last in no split (the held-out odometry test sequence); every drive is an odometry sequence whose
    poses file chains to the driven path; and the other drives are byte for byte those of the world with two."""
    from superdepth.data.synthetic.path import long_drive_path, vehicle_path
    from superdepth.data.synthetic.rig import make_rig

    root = three_long_world
    info = json.loads((root / "world.json").read_text())
    names = [f"{DATE}_drive_{d + 1:04d}_sync" for d in range(6)]
    assert info["spec"]["odometry_drives"] == 3
    assert info["drives"] == names and info["frames_per_drive"] == [2, 2, 2, 5, 5, 5]
    assert info["splits"] == {"train": [names[0], names[3], names[4]], "val": [names[1]], "test": [names[2]]}
    assert info["odometry_sequences"] == {f"{d:02d}": names[d] for d in range(6)}
    splits = {
        s: (root / "splits" / "synthetic" / f"{s}_files.txt").read_text().splitlines() for s in ("train", "val", "test")
    }
    # The long drives' train frames keep both neighbours; the 2-frame depth drives list every frame.
    assert splits["train"] == (
        [f"{DATE}/{names[0]} {k} l" for k in (0, 1)] + [f"{DATE}/{names[d]} {k} l" for d in (3, 4) for k in (1, 2, 3)]
    )
    assert splits["val"] == [f"{DATE}/{names[1]} {k} l" for k in (0, 1)]
    assert splits["test"] == [f"{DATE}/{names[2]} {k} l" for k in (0, 1)]
    assert not any(names[5] in line for lines in splits.values() for line in lines)

    rig = make_rig(160, 48)
    for drive, frames in enumerate(info["frames_per_drive"]):
        vehicle = vehicle_path(0, drive, frames, 3)
        if drive >= 3:
            np.testing.assert_array_equal(vehicle, long_drive_path(0, drive, frames))
        truth = vehicle @ rig.vehicle_from_cam0
        poses = read_poses(root / "odometry" / "poses" / f"{drive:02d}.txt")
        assert len(poses) == frames
        np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-9)
        chained = [truth[0]]
        for k in range(1, frames):
            chained.append(chained[-1] @ np.linalg.inv(poses[k - 1]) @ poses[k])
        np.testing.assert_allclose(np.array(chained), truth, atol=1e-6)
        sequence = root / "odometry" / "sequences" / f"{drive:02d}"
        assert len((sequence / "times.txt").read_text().split()) == frames
        assert len(list((sequence / "image_3").glob("*.png"))) == frames
        assert (sequence / "image_2" / "000001.png").read_bytes() == (
            root / "raw" / DATE / names[drive] / "image_02" / "data" / "0000000001.png"
        ).read_bytes()

    # A third long drive adds drive 6 (sequence 05) and changes nothing else but world.json and the splits.
    two, three = tree_digest(odometry_world), tree_digest(root)
    added = {k for k in three if names[5] in k or k.startswith(("odometry/sequences/05/", "odometry/poses/05."))}
    assert added and not added & set(two)
    rewritten = {"world.json", "splits/synthetic/train_files.txt"}
    assert {k: v for k, v in three.items() if k not in added | rewritten} == {
        k: v for k, v in two.items() if k not in rewritten
    }
    with pytest.raises(WorldError, match="odometry_drives=3.*odometry_drives=2"):
        ensure_world(root, **ODOMETRY_TINY)
    with pytest.raises(WorldError, match="odometry_drives=2.*odometry_drives=3"):
        ensure_world(odometry_world, **THREE_LONG_TINY)


def test_default_count_of_long_drives_and_the_recorded_spec():
    from superdepth.data.synthetic.world import DEFAULT_ODOMETRY_DRIVES, DEFAULT_ODOMETRY_FRAMES, WorldSpec

    spec = WorldSpec(odometry=True)
    assert DEFAULT_ODOMETRY_DRIVES == spec.odometry_drives == 4 and spec.long_drives() == [10, 11, 12, 13]
    assert spec == WorldSpec(odometry=True, odometry_drives=4)
    assert spec.split_drives() == {"train": [0, 1, 2, 3, 4, 5, 6, 10, 11, 12], "val": [7], "test": [8, 9]}
    assert spec.drive_frames() == [40] * 10 + [DEFAULT_ODOMETRY_FRAMES] * 4
    two = WorldSpec(odometry=True, odometry_drives=2)
    assert two.long_drives() == [10, 11] and two.drive_frames() == [40] * 10 + [DEFAULT_ODOMETRY_FRAMES] * 2
    assert two.split_drives() == {"train": [0, 1, 2, 3, 4, 5, 6, 10], "val": [7], "test": [8, 9]}
    # Without odometry neither long-drive parameter is part of the world (its world.json is as before).
    plain = WorldSpec()
    assert plain.long_drives() == [] and plain.drive_frames() == [40] * 10
    assert "odometry_drives" not in plain.to_dict() and "odometry_frames" not in plain.to_dict()
    assert WorldSpec(odometry_drives=5).to_dict() == plain.to_dict()
    assert spec.to_dict()["odometry_drives"] == 4


def test_fewer_than_two_long_drives_are_refused(tmp_path, capsys):
    from superdepth.data.synthetic.world import WorldSpec

    for bad in (1, 0, -1):
        with pytest.raises(
            ValueError,
            match=r"odometry_drives must be >= 2 \(at least one long drive in the train "
            r"split and one held out as the odometry test sequence\), got " + str(bad),
        ):
            ensure_world(tmp_path / "one", **{**ODOMETRY_TINY, "odometry_drives": bad})
    assert not (tmp_path / "one").exists()
    for wrong in (2.0, True, "3"):
        with pytest.raises(TypeError, match="odometry_drives must be an int"):
            WorldSpec(odometry=True, odometry_drives=wrong)
    assert WorldSpec(odometry=True, odometry_drives=np.int64(3)).to_dict()["odometry_drives"] == 3
    with pytest.raises(SystemExit):
        synth_main(["--out", str(tmp_path / "cli"), "--odometry", "--odometry-drives", "1", "--no-progress"])
    error = capsys.readouterr().err
    assert "--odometry-drives" in error and "must be >= 2, got 1" in error
    assert not (tmp_path / "cli").exists()


def test_cli_odometry_drives_flag(tmp_path):
    from superdepth.cli.synth import build_parser

    assert build_parser().parse_args(["--out", "x"]).odometry_drives == 4
    assert (
        synth_main(
            [
                "--out",
                str(tmp_path / "cli"),
                "--drives",
                "3",
                "--frames",
                "1",
                "--width",
                "32",
                "--height",
                "16",
                "--odometry",
                "--odometry-frames",
                "2",
                "--odometry-drives",
                "3",
                "--no-progress",
            ]
        )
        == 0
    )
    info = json.loads((tmp_path / "cli" / "world.json").read_text())
    assert info["complete"] is True and info["spec"]["odometry_drives"] == 3
    assert info["frames_per_drive"] == [1, 1, 1, 2, 2, 2]
    assert info["splits"]["train"] == [f"{DATE}_drive_{d:04d}_sync" for d in (1, 4, 5)]
    assert sorted(info["odometry_sequences"]) == ["00", "01", "02", "03", "04", "05"]
    assert len((tmp_path / "cli" / "odometry" / "poses" / "05.txt").read_text().splitlines()) == 2


def test_world_json_without_odometry_drives_holds_two_long_drives(odometry_world, tmp_path):
    """A world.json written before odometry_drives existed (1.3 worlds of this generator's first form) records no
    count: it has 2 long drives and is reused as it is; another count is refused, naming the parameter."""
    import shutil

    target = tmp_path / "no_count"
    shutil.copytree(odometry_world, target)
    info = json.loads((target / "world.json").read_text())
    del info["spec"]["odometry_drives"]
    (target / "world.json").write_text(json.dumps(info))
    recorded = (target / "world.json").read_text()
    images = sorted((target / "raw").rglob("*.png"))
    before = [image.stat().st_ino for image in images]
    ensure_world(target, **ODOMETRY_TINY)
    assert [image.stat().st_ino for image in images] == before
    assert (target / "world.json").read_text() == recorded
    with pytest.raises(WorldError, match="odometry_drives=2.*odometry_drives=3"):
        ensure_world(target, **THREE_LONG_TINY)


def test_preview_draws_each_drive_on_the_worlds_own_poses():
    """The preview's poses are the world's: drive_path for a depth drive, long_drive_path for a long one (of the
    world with its default long drives, or with --odometry-drives more)."""
    from superdepth.data.synthetic.path import drive_path, long_drive_path
    from superdepth.data.synthetic.preview import check_drive_frame, main, preview_poses, preview_spec

    spec = preview_spec(odometry_drives=2, odometry_frames=30)
    np.testing.assert_array_equal(preview_poses(spec, 8, 2), drive_path(0, 8, 40))
    np.testing.assert_array_equal(preview_poses(spec, 11, 29), long_drive_path(0, 11, 30))
    assert not np.allclose(preview_poses(spec, 11, 0)[1], drive_path(0, 11, 30)[1])
    with pytest.raises(ValueError, match="drive must be 0 .. 11"):
        check_drive_frame(spec, 12, 0)
    np.testing.assert_array_equal(
        preview_poses(preview_spec(odometry_drives=3, odometry_frames=30), 12, 0), long_drive_path(0, 12, 30)
    )
    with pytest.raises(ValueError, match="frame must be 0 .. 39 for drive 8"):
        check_drive_frame(spec, 8, 40)
    with pytest.raises(SystemExit):
        main(["--drive", "14", "--out", "unused.png"])  # the default world's long drives are 10-13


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
    assert (
        synth_main(
            [
                "--out",
                str(tmp_path / "cli"),
                "--drives",
                "3",
                "--frames",
                "1",
                "--width",
                "32",
                "--height",
                "16",
                "--no-progress",
            ]
        )
        == 0
    )
    assert (tmp_path / "cli" / "world.json").exists()
    with pytest.raises(SystemExit):
        synth_main(["--out", str(tmp_path / "cli2"), "--width", "-4"])
    assert "width" in capsys.readouterr().err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    assert synth_main(["--out", str(tmp_path / "full"), "--no-progress"]) == 2
    assert "not empty" in capsys.readouterr().err


def test_depth_drives_drive_as_in_generator_1_2():
    """The depth drives keep 1.2's path (so their frames stay byte-identical): a digest of 1.2's poses, rounded
    to 1e-8 so that last-bit differences of a platform's sin / cos do not matter, and the same shortening rule."""
    from superdepth.data.synthetic.path import drive_path, vehicle_path

    digest = hashlib.sha256()
    for drive in range(10):
        poses = drive_path(0, drive, 40)
        np.testing.assert_array_equal(vehicle_path(0, drive, 40, 10), poses)
        digest.update((np.round(poses, 8) + 0.0).tobytes())
    assert digest.hexdigest() == "a0d68ea5b9792137da932d1638d99edc8d92da85c3cf5e36de3036fc6a86b4ee"
    long = drive_path(0, 5, 300)
    steps = np.linalg.norm(np.diff(long[:, :3, 3], axis=0), axis=1)
    assert steps.min() > 0.3 and steps.max() < 1.15  # about 1 m per frame
    np.testing.assert_array_equal(drive_path(0, 5, 30), long[:30])


def _stops(poses: np.ndarray) -> list[tuple[int, int]]:
    """(first frame, frames) of each run of >= 2 exactly equal consecutive poses."""
    same = np.array([np.array_equal(a, b) for a, b in zip(poses[:-1], poses[1:])] + [False])
    runs, k = [], 0
    while k < len(same):
        if same[k]:
            start = k
            while same[k]:
                k += 1
            runs.append((start, k - start + 1))
        k += 1
    return runs


def test_long_drives_speed_up_slow_down_and_stop_as_a_car():
    from superdepth.data.synthetic.path import FRAME_RATE_HZ, long_drive_path, vehicle_path

    for drive in (10, 11):
        poses = long_drive_path(0, drive, 1000)
        np.testing.assert_array_equal(vehicle_path(0, drive, 1000, 10), poses)
        speed = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) * FRAME_RATE_HZ
        assert speed.max() <= 15.0 + 1e-6 and speed.max() > 12.0  # up to ~54 km/h
        assert 5.5 < speed.mean() < 9.5
        assert speed[:5].min() > 5.0  # the drive starts moving
        acceleration = np.diff(speed) * FRAME_RATE_HZ
        assert acceleration.max() < 2.05 and acceleration.min() > -3.05  # pulling away <= 2, braking <= 3 m/s^2
        assert acceleration.max() > 1.9 and acceleration.min() < -2.9
        # Stops: 2-5 s of exactly equal poses (position and attitude), at least one per 1000 frames.
        stops = _stops(poses)
        assert stops and all(19 <= frames <= 52 for first, frames in stops if first + frames < len(poses))  # uncut
        standing = np.zeros(len(speed), bool)
        for first, frames in stops:
            standing[first : first + frames - 1] = True
        np.testing.assert_array_equal(speed == 0.0, standing)  # no motion anywhere else
        yaw = np.unwrap(np.arctan2(poses[:, 1, 0], poses[:, 0, 0]))
        yaw_rate = np.diff(yaw) * FRAME_RATE_HZ
        assert np.abs(np.diff(yaw)).max() < np.deg2rad(5.0)  # smooth, even through the junction turns
        assert np.ptp(yaw) > np.deg2rad(80.0)  # and there are junction turns
        assert np.abs(yaw_rate * speed).max() < 2.6  # lateral acceleration <= ~2.5 m/s^2
        slow = speed[np.abs(yaw_rate) > np.deg2rad(30.0)]  # in the turns: ~3.5 m/s right, ~4.7 m/s left
        assert slow.size and slow.max() < 5.2
        pitch = np.arcsin(-poses[:, 2, 0])
        roll = np.arctan2(poses[:, 2, 1], poses[:, 2, 2])
        assert np.deg2rad(0.5) < np.abs(pitch).max() < np.deg2rad(1.1) and 0 < np.abs(roll).max() < np.deg2rad(1.0)


def test_long_drive_is_deterministic_and_extends_short_ones():
    from superdepth.data.synthetic.path import long_drive_path

    poses = long_drive_path(0, 11, 700)
    np.testing.assert_array_equal(long_drive_path(0, 11, 700), poses)
    for frames in (1, 2, 30, 400):
        np.testing.assert_array_equal(long_drive_path(0, 11, frames), poses[:frames])
    assert not np.allclose(long_drive_path(1, 11, 30), poses[:30])
    assert not np.allclose(long_drive_path(0, 10, 30), poses[:30])
    with pytest.raises(ValueError, match="frames"):
        long_drive_path(0, 11, 0)


def test_default_long_drives_are_long_enough_for_the_800_m_segments():
    """Every long drive of seed 0 at the default length exceeds 1 km along camera 0's path (the devkit's segments
    reach 800 m); computed from the path, nothing rendered."""
    from superdepth.data.synthetic.rig import make_rig
    from superdepth.data.synthetic.world import DEFAULT_ODOMETRY_FRAMES, WorldSpec, odometry_poses

    spec = WorldSpec(odometry=True)
    rig = make_rig(spec.width, spec.height)
    assert spec.long_drives() == list(range(spec.drives, spec.drives + 4))
    for drive in spec.long_drives():
        poses = odometry_poses(spec.seed, drive, DEFAULT_ODOMETRY_FRAMES, rig, drives=spec.drives)
        np.testing.assert_array_equal(poses, odometry_poses(spec.seed, drive, DEFAULT_ODOMETRY_FRAMES, rig))
        assert np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1).sum() > 1000.0
        assert len(_stops(spec.vehicle_poses(drive))) >= 2


def test_stopped_frames_are_rendered_once_with_the_bytes_of_a_full_render(tmp_path, monkeypatch):
    """A stop (equal consecutive poses) renders the scene once, even where a render task starts inside it; only
    the per-frame sensor noise differs, and every file equals what render_frame gives for that frame."""
    from superdepth.data.synthetic import kitti_format as kf
    from superdepth.data.synthetic import world as world_module
    from superdepth.data.synthetic.path import drive_path
    from superdepth.data.synthetic.render import DriveScene, render_frame
    from superdepth.data.synthetic.rig import make_rig

    moving = drive_path(0, 0, 3)
    poses = moving[[0, 1, 1, 1, 2]]  # standing still at frames 1-3
    monkeypatch.setattr(world_module, "vehicle_path", lambda seed, drive, frames, drives: poses[:frames])
    calls = {"render_frame": 0, "noise_free": 0}

    def counting(name, function):
        def wrapped(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)

        return wrapped

    monkeypatch.setattr(world_module, "render_frame", counting("render_frame", world_module.render_frame))
    monkeypatch.setattr(world_module, "render_noise_free", counting("noise_free", world_module.render_noise_free))
    spec = world_module.WorldSpec(drives=3, frames=5, width=48, height=16)
    rig = make_rig(spec.width, spec.height)
    scene = DriveScene.build(spec.seed, poses)
    right_gain = 1.0 + spec.sensor.exposure_spread * (2.0 * np.random.default_rng([0, 4 << 20, 0]).random() - 1.0)
    expected = {}
    for k in range(5):
        frame = render_frame(scene, rig, poses[k], spec.sensor, np.random.default_rng([0, 5 << 20, 0, k]), right_gain)
        expected[k] = [
            kf.png_bytes(frame.left),
            kf.png_bytes(frame.right),
            kf.velodyne_bytes(frame.lidar),
            kf.depth_png_bytes(frame.depth_left),
            kf.depth_png_bytes(frame.depth_right),
        ]
    for todo, renders in (([0, 1, 2, 3, 4], (2, 1)), ([2, 3, 4], (1, 1)), ([3], (1, 0))):
        calls.update(render_frame=0, noise_free=0)
        root = tmp_path / "-".join(map(str, todo))
        assert world_module._render_frames(root, spec, 0, 5, todo) == len(todo)
        assert (calls["render_frame"], calls["noise_free"]) == renders
        drive_dir = root / "raw" / DATE / f"{DATE}_drive_0001_sync"
        for k in todo:
            written = [path.read_bytes() for path in world_module._frame_files(drive_dir, k)[:5]]
            assert written == expected[k], k
    assert expected[1][0] != expected[2][0] and expected[1][2:] == expected[2][2:]  # only the noise differs


def test_relinking_a_linked_file_leaves_no_partial_behind(tmp_path):
    """Upgrading or completing a world links its odometry files again; rename() of two links of one file is a
    no-op, which used to leave a hidden `.partial` link per file (19200 in a 4 x 1550-frame world)."""
    from superdepth.data.synthetic.kitti_format import link_or_copy

    source, target = tmp_path / "raw.png", tmp_path / "odometry" / "000000.png"
    source.write_bytes(b"frame")
    link_or_copy(source, target)
    link_or_copy(source, target)
    assert sorted(p.name for p in target.parent.iterdir()) == ["000000.png"]
    assert target.samefile(source)
    # A target that is another file is still replaced by a link of the source.
    other = tmp_path / "new.png"
    other.write_bytes(b"new frame")
    link_or_copy(other, target)
    assert target.samefile(other) and sorted(p.name for p in target.parent.iterdir()) == ["000000.png"]
