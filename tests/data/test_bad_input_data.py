"""Bad input data is refused, naming the file, instead of giving silently wrong results (issue 12, section 4).

One test per class the bad-input trial found: images of another size than their calibration, 16-bit PNGs,
EXIF-rotated JPEGs, malformed velodyne scans, poses files that do not match their sequence, split entries outside
the data root, and non-finite or undecodable calibration files. Every tree is a few 48x16 images.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from PIL import Image

from superdepth.data.kitti.calib import CalibrationError, read_odometry_calibration, read_raw_calibration
from superdepth.data.kitti.export_gt import export_gt_depths
from superdepth.data.kitti.frames import read_rgb_image
from superdepth.data.kitti.odometry import KittiOdometryDataset, OdometrySequence, read_poses
from superdepth.data.kitti.raw import KittiRawDataset
from superdepth.data.kitti.splits import read_split_file
from superdepth.data.kitti.velodyne import read_velodyne_points
from superdepth.errors import DataError, SuperDepthError

from helpers.kitti_tree import write_odometry_tree, write_raw_tree, write_split

DATE = "2011_09_26"
DRIVE = f"{DATE}/{DATE}_drive_0001_sync"
H, W = 8, 24  # training resolution; the trees are 48x16


def _raw_image(root, camera: int, frame: int):
    return root / DRIVE / f"image_0{camera}" / "data" / f"{frame:010d}.png"


# 1. An image of another size than its calibration would get a wrongly scaled K.
def test_an_image_of_another_size_than_its_calibration_is_refused(tmp_path):
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 2}, oxts=False)
    small = _raw_image(root, 2, 1)
    Image.new("RGB", (24, 8)).save(small)  # half the drive's 48x16: K scaled from 48 would double the focal
    split = write_split(tmp_path / "s.txt", [f"{DRIVE} 0 l", f"{DRIVE} 1 l"])
    dataset = KittiRawDataset(root, split, height=H, width=W)
    assert dataset[0]["image"].shape == (3, H, W)
    expected = r"0000000001\.png: image is 24x8 px, but S_rect_02 of .*calib_cam_to_cam\.txt is 48x16 px"
    with pytest.raises(DataError, match=expected):
        dataset[1]

    # The odometry calib.txt has no size: the sequence's first image stands for it, for both cameras.
    odometry = write_odometry_tree(tmp_path / "odometry", {"00": 3})
    Image.new("RGB", (24, 8)).save(odometry / "sequences" / "00" / "image_3" / "000002.png")
    sequence = KittiOdometryDataset(odometry, sequences=["00"], height=H, width=W)
    sequence[1]
    expected = r"image_3/000002\.png: image is 24x8 px, but the sequence's first image .*image_2/000000\.png"
    with pytest.raises(DataError, match=expected):
        sequence[2]


# 2. A 16-bit PNG was clipped to 255 by PIL's convert("RGB").
def test_sixteen_bit_png_is_scaled_to_eight_bit(tmp_path):
    gradient = np.linspace(0, 65535, 48 * 16).round().astype(np.uint16).reshape(16, 48)
    gradient[0, :4] = [0, 128, 129, 65535]  # the rounding edges: 128 -> 0, 129 -> 1
    Image.fromarray(gradient).save(tmp_path / "g16.png")
    assert Image.open(tmp_path / "g16.png").mode.startswith("I")
    decoded = np.asarray(read_rgb_image(tmp_path / "g16.png"))
    expected = np.round(gradient / 257.0).astype(np.uint8)
    assert decoded.shape == (16, 48, 3) and decoded.dtype == np.uint8
    np.testing.assert_array_equal(decoded, np.repeat(expected[:, :, None], 3, axis=2))
    assert decoded[0, :4, 0].tolist() == [0, 0, 1, 255] and decoded.max() == 255 and decoded.min() == 0
    # An 8-bit image stored as 16 bit (v * 257) comes back exactly; 8-bit grayscale becomes RGB as before.
    eight = np.arange(256, dtype=np.uint16).reshape(16, 16)
    Image.fromarray(eight * 257).save(tmp_path / "expanded.png")
    np.testing.assert_array_equal(np.asarray(read_rgb_image(tmp_path / "expanded.png"))[:, :, 1], eight)
    Image.fromarray(eight.astype(np.uint8)).save(tmp_path / "gray8.png")
    gray = np.asarray(read_rgb_image(tmp_path / "gray8.png"))
    np.testing.assert_array_equal(gray, np.repeat(eight[:, :, None], 3, axis=2))


# 3. An EXIF-rotated JPEG was used in its stored orientation.
def test_exif_orientation_is_applied(tmp_path):
    stored = np.zeros((16, 32, 3), dtype=np.uint8)  # 32 wide, 16 high: top half white, bottom half black
    stored[:8] = 255
    exif = Image.Exif()
    exif[0x0112] = 6  # displayed rotated 90 degrees clockwise: the stored top ends up on the right
    Image.fromarray(stored).save(tmp_path / "phone.jpg", exif=exif, quality=95)
    image = read_rgb_image(tmp_path / "phone.jpg")
    assert image.size == (16, 32)
    pixels = np.asarray(image).astype(float)
    assert pixels[:, 10:].mean() > 240 and pixels[:, :6].mean() < 15
    # Without the tag nothing moves.
    Image.fromarray(stored).save(tmp_path / "plain.jpg", quality=95)
    assert read_rgb_image(tmp_path / "plain.jpg").size == (32, 16)


# 4. A velodyne scan must be a non-zero number of whole finite points; an empty one is not skipped silently.
@pytest.mark.parametrize(
    ("content", "message"),
    [
        (bytes(2 * 16 + 2), r"multiple of 16 bytes .*got 34 bytes \(2 points and 2 bytes\)"),
        (b"", r"non-zero multiple of 16 bytes .*got 0 bytes"),
        (np.array([[1, 2, 3, 0.5], [4, np.nan, 6, 0.5]], np.float32).tobytes(), r"1 non-finite value.*point 1"),
    ],
    ids=["two_bytes_past_a_point", "empty", "nan"],
)
def test_malformed_velodyne_scans_are_refused(tmp_path, content, message):
    scan = tmp_path / "0000000000.bin"
    scan.write_bytes(content)
    with pytest.raises(DataError, match=rf"0000000000\.bin: .*{message}"):
        read_velodyne_points(scan)


def test_an_empty_velodyne_scan_fails_the_ground_truth_export(tmp_path):
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 2}, oxts=False)
    (root / DRIVE / "velodyne_points" / "data" / "0000000001.bin").write_bytes(b"")
    split = write_split(tmp_path / "test_files.txt", [f"{DRIVE} 0 l", f"{DRIVE} 1 l"])
    with pytest.raises(DataError, match=r"velodyne_points/data/0000000001\.bin: .*got 0 bytes"):
        export_gt_depths(root, split, tmp_path / "gt.npz", progress=False)
    assert not (tmp_path / "gt.npz").exists()


# 5. A poses file must hold one finite pose per image of its sequence.
def test_poses_must_match_the_sequence_and_be_finite(tmp_path):
    root = write_odometry_tree(tmp_path / "odometry", {"00": 4})
    poses_file = root / "poses" / "00.txt"
    good = poses_file.read_text()
    poses_file.write_text(good + good.splitlines()[-1] + "\n")  # one line longer than the 4 images
    with pytest.raises(DataError, match=r"poses/00\.txt: 5 poses, but sequence 00 has 4 images"):
        KittiOdometryDataset(root, sequences=["00"], height=H, width=W, context_offsets=(-1, 1))
    with pytest.raises(DataError, match=r"poses/00\.txt: 5 poses"):
        OdometrySequence(root, "00").camera_poses()

    lines = good.splitlines()
    lines[1] = " ".join(["nan"] + lines[1].split()[1:])
    poses_file.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"poses/00\.txt:2: a pose must be finite"):
        read_poses(poses_file)
    lines[1] = " ".join(lines[2].split()[:11])
    poses_file.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"poses/00\.txt:2: a pose has 12 numbers .*got 11"):
        read_poses(poses_file)


# 5b. Numbers in split files are ASCII digits: str.isdigit also takes '²' (which int() refuses: a bare ValueError)
# and '٣' (which int() reads as 3: a frame the line does not name in any digits its author typed).
@pytest.mark.parametrize(
    "frame", ["\u00b2", "\u0663", "\uff11"], ids=["superscript-two", "arabic-three", "fullwidth-one"]
)
def test_a_frame_written_in_other_digits_is_refused_with_the_line(tmp_path, frame):
    split = write_split(tmp_path / "s.txt", [f"{DRIVE} 0 l", f"{DRIVE} {frame} l"])
    with pytest.raises(DataError, match=r"s\.txt:2: frame index must be a non-negative integer"):
        read_split_file(split)
    odometry = write_split(tmp_path / "odo.txt", [f"{frame} 0 l"])
    with pytest.raises(DataError, match=r"odo\.txt:1: odometry sequence must be a number"):
        read_split_file(odometry, layout="odometry")
    godard = write_split(tmp_path / "godard.txt", [f"{DRIVE}/image_02/data/{frame}.jpg"])
    with pytest.raises(DataError, match=r"godard\.txt:1: expected"):
        read_split_file(godard)


def test_only_image_files_are_frames_of_an_odometry_sequence(tmp_path):
    # A stray file with a numeric name (a note, a depth map of another tool) is not a frame of the sequence.
    root = write_odometry_tree(tmp_path / "odometry", {"00": 4}, 48, 16)
    (root / "sequences" / "00" / "image_2" / "000004.txt").write_text("not an image")
    assert OdometrySequence(root, "00").frames == [0, 1, 2, 3]
    from superdepth.data.kitti.odometry import OdometryLayout, sequence_entries

    assert [e.frame for e in sequence_entries(OdometryLayout(root), ["00"])] == [0, 1, 2, 3]


# 6. Split entries name folders inside the data root only.
def test_split_entries_outside_the_data_root_are_refused(tmp_path):
    for bad in ("../outside_sync", f"{DATE}/../../outside_sync", "/outside_sync"):
        split = write_split(tmp_path / "s.txt", [f"{DRIVE} 0 l", f"{bad} 1 l"])
        with pytest.raises(DataError, match=r"s\.txt:2: folder .* must be relative to the data root"):
            read_split_file(split)
    split = write_split(tmp_path / "godard.txt", [f"../{DATE}_drive_0001_sync/image_02/data/0000000001.jpg"])
    with pytest.raises(DataError, match=r"godard\.txt:1: folder"):
        read_split_file(split)

    # A split's text cannot leave the root, but symlinks inside the root are its owner's (drives on several disks)
    # and are followed.
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 2}, oxts=False)
    outside = write_raw_tree(tmp_path / "elsewhere", {DRIVE: 2}, oxts=False)
    os.symlink(outside / DRIVE, root / DATE / f"{DATE}_drive_0002_sync")
    linked = write_split(tmp_path / "linked.txt", [f"{DRIVE} 0 l", f"{DATE}/{DATE}_drive_0002_sync 1 l"])
    assert len(KittiRawDataset(root, linked, height=H, width=W)) == 2
    # The same check guards every layout that builds folder paths itself.
    from superdepth.data.kitti.splits import SplitEntry, check_inside_root

    escaping = SplitEntry(folder="x", frame=0, side="l", split_file=linked, line_number=3)
    with pytest.raises(
        DataError, match=r"inside the data root .*linked\.txt: line 3: folder 'x' resolves to .*outside"
    ):
        check_inside_root([escaping], root, lambda entry: root / ".." / "outside")
    # A symlinked root is fine.
    os.symlink(root, tmp_path / "root_link")
    ok = write_split(tmp_path / "ok.txt", [f"{DRIVE} 1 l"])
    assert len(KittiRawDataset(tmp_path / "root_link", ok, height=H, width=W)) == 1


# 7. Calibration values must be finite with positive focal lengths; a binary file is a calibration error.
def test_bad_calibration_values_and_binary_files_are_calibration_errors(tmp_path):
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 2}, oxts=False)
    cam_file = root / DATE / "calib_cam_to_cam.txt"
    good = cam_file.read_text()
    lines = good.splitlines()
    number = next(i for i, line in enumerate(lines) if line.startswith("P_rect_02:"))
    tokens = lines[number].split()
    lines[number] = " ".join([tokens[0], "nan"] + tokens[2:])  # fx of camera 2
    cam_file.write_text("\n".join(lines) + "\n")
    expected = rf"calib_cam_to_cam\.txt:{number + 1}: entry 'P_rect_02' holds non-finite value\(s\) nan"
    with pytest.raises(CalibrationError, match=expected):
        read_raw_calibration(root / DATE)
    # Checked when the dataset is built, not at the first validation batch.
    with pytest.raises(CalibrationError, match=r"calib_cam_to_cam\.txt:\d+: entry 'P_rect_02'"):
        KittiRawDataset(root, write_split(tmp_path / "s.txt", [f"{DRIVE} 0 l"]), height=H, width=W)

    cam_file.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00binary")
    with pytest.raises(CalibrationError, match=r"calib_cam_to_cam\.txt: not a text calibration file"):
        read_raw_calibration(root / DATE)

    odometry = write_odometry_tree(tmp_path / "odometry", {"00": 2})
    calib = odometry / "sequences" / "00" / "calib.txt"
    lines = calib.read_text().splitlines()
    lines[2] = "P2: -" + lines[2].split(": ", 1)[1]
    calib.write_text("\n".join(lines) + "\n")
    expected = r"calib\.txt: entry 'P2' has focal lengths fx=-40, fy=40 px; both must be positive"
    with pytest.raises(CalibrationError, match=expected):
        read_odometry_calibration(calib)
    assert issubclass(CalibrationError, SuperDepthError)


# 8. An exported ground-truth file must hold the split's lines, in order, and maps of its images' size, finite and
# >= 0: a file of the same length from another split, or of cropped maps, scored every image against wrong depths.
def _exported_gt(root, tmp_path, lines):
    split = write_split(tmp_path / "test_files.txt", lines)
    return split, export_gt_depths(root, split, tmp_path / "gt.npz", progress=False)


def test_a_ground_truth_file_of_another_split_of_the_same_length_is_refused(tmp_path):
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 3}, oxts=False)
    _, gt = _exported_gt(root, tmp_path, [f"{DRIVE} 0 l", f"{DRIVE} 1 l", f"{DRIVE} 2 l"])
    reordered = write_split(tmp_path / "other.txt", [f"{DRIVE} 0 l", f"{DRIVE} 2 l", f"{DRIVE} 1 l"])
    expected = rf"gt\.npz: depth map 1 is of '{DRIVE} 1 l' but line 2 of .*other\.txt is '{DRIVE} 2 l'"
    with pytest.raises(DataError, match=expected):
        KittiRawDataset(root, reordered, height=H, width=W, gt=gt)
    # The same lines written another way (zero-padded frames) are the same split.
    padded = write_split(tmp_path / "padded.txt", [f"{DRIVE} {f:010d} l" for f in range(3)])
    assert len(KittiRawDataset(root, padded, height=H, width=W, gt=gt)) == 3


@pytest.mark.parametrize(
    ("bad_map", "message"),
    [
        (np.ones((16, 44), np.float32), r"is 44x16 px, but S_rect_02 of .* is 48x16 px"),
        (np.full((16, 48), np.nan, np.float32), r"holds 768 non-finite value\(s\)"),
        (np.full((16, 48), -1.0, np.float32), r"holds 768 negative depth\(s\)"),
    ],
    ids=["cropped", "nan", "negative"],
)
def test_a_ground_truth_map_of_another_size_or_with_bad_values_is_refused(tmp_path, bad_map, message):
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 2}, oxts=False)
    split, gt = _exported_gt(root, tmp_path, [f"{DRIVE} 0 l", f"{DRIVE} 1 l"])
    with np.load(gt, allow_pickle=False) as npz:
        arrays = {name: npz[name] for name in npz.files}
    arrays["depth_00001"] = bad_map
    np.savez_compressed(gt, **arrays)
    dataset = KittiRawDataset(root, split, height=H, width=W, gt=gt)
    assert dataset[0]["gt_depth"].shape == (1, 16, 48)
    with pytest.raises(DataError, match=rf"gt\.npz: depth map 1 \('depth_00001'\) {message}"):
        dataset[1]
