"""Raw and odometry datasets, ground-truth export and the DataModule on small hand-written KITTI trees."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from superdepth.cli.export_gt import main
from superdepth.data.datamodule import KittiDataModule, collate_samples
from superdepth.data.kitti.export_gt import export_gt_depths, read_gt_npz
from superdepth.data.kitti.odometry import KittiOdometryDataset, OdometrySequence
from superdepth.data.kitti.raw import KittiRawDataset, RawLayout, oxts_to_pose

from helpers.kitti_tree import write_odometry_tree, write_raw_tree, write_split

DRIVE_A = "2011_09_26/2011_09_26_drive_0001_sync"
DRIVE_B = "2011_09_26/2011_09_26_drive_0002_sync"
H, W = 8, 24


@pytest.fixture(scope="module")
def raw_root(tmp_path_factory):
    return write_raw_tree(tmp_path_factory.mktemp("raw"), {DRIVE_A: 4, DRIVE_B: 3})


@pytest.fixture(scope="module")
def odometry_root(tmp_path_factory):
    return write_odometry_tree(tmp_path_factory.mktemp("odometry"), {"00": 5, "01": 3})


def test_raw_sample_keys_shapes_and_context_poses(raw_root, tmp_path):
    split = write_split(tmp_path / "s.txt", [f"{DRIVE_A} 1 l", f"{DRIVE_A} 2 l"])
    dataset = KittiRawDataset(raw_root, split, height=H, width=W, context_offsets=(-1, 1), gt="velodyne")
    sample = dataset[0]
    assert sample["image"].shape == (3, H, W) and sample["stereo"].shape == (3, H, W)
    assert sample["context"].shape == (2, 3, H, W) and "context_stereo" not in sample
    assert sample["gt_depth"].shape == (1, 16, 48)  # the raw resolution of the tree
    assert sample["baseline"].dtype == torch.float32 and float(sample["baseline"]) == pytest.approx(0.54)
    # K: focal 40 at width 48 -> 20 at width 24; cx (47 / 2 + 0.5) / 2 - 0.5.
    assert float(sample["K"][0, 0]) == pytest.approx(20.0) and float(sample["K"][0, 2]) == pytest.approx(11.5)
    # The rig moves 1 m forward per frame (OXTS): a static point is 1 m closer in the next frame.
    t_next = sample["context_pose"][1, :3, 3]
    assert float(t_next[2]) == pytest.approx(-1.0, abs=0.01) and float(t_next[:2].abs().max()) < 0.05
    assert float(sample["context_pose"][0, 2, 3]) == pytest.approx(1.0, abs=0.01)
    assert sample["drive"] == DRIVE_A and int(sample["frame"]) == 1 and int(sample["camera"]) == 2
    # Loaded context is the neighbouring frames' image.
    assert torch.equal(sample["context"][1], dataset[1]["image"])


def test_raw_poses_are_relative_to_the_drives_first_imu_position_in_float32(raw_root, tmp_path):
    # Absolute Mercator coordinates are millions of metres (float32 steps of 0.5 m there); the world's origin is
    # the first packet's IMU position, as pykitti's T_w_imu, so the batch's float32 `pose` keeps millimetres.
    split = write_split(tmp_path / "s.txt", [f"{DRIVE_A} {frame} l" for frame in range(4)])
    poses = [sample["pose"] for sample in KittiRawDataset(raw_root, split, height=H, width=W)]
    assert all(pose.dtype == torch.float32 for pose in poses)
    assert float(poses[0][:3, 3].norm()) < 3.0  # the camera's mounting offset from the IMU, not kilometres
    for frame in range(1, 4):  # 1 m east per frame (the tree's OXTS), to float32 precision
        step = (poses[frame][:3, 3] - poses[0][:3, 3]).double().numpy()
        np.testing.assert_allclose(step, [float(frame), 0.0, 0.0], atol=1e-3)


def test_oxts_pose_known_answers():
    scale = np.cos(np.deg2rad(49.0))
    north = (
        oxts_to_pose(np.array([49.0 + 1e-5, 8.4, 100.0, 0, 0, 0]), scale)[:3, 3]
        - oxts_to_pose(np.array([49.0, 8.4, 100.0, 0, 0, 0]), scale)[:3, 3]
    )
    # 1e-5 degrees of latitude is 1.113 m north.
    np.testing.assert_allclose(north, [0.0, 1.1132, 0.0], atol=2e-4)
    facing_north = oxts_to_pose(np.array([49.0, 8.4, 100.0, 0, 0, np.pi / 2]), scale)
    np.testing.assert_allclose(facing_north[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)


def test_right_lines_are_mirrored_into_canonical_samples(raw_root, tmp_path):
    split = write_split(tmp_path / "s.txt", [f"{DRIVE_A} 1 l", f"{DRIVE_A} 1 r"])
    dataset = KittiRawDataset(raw_root, split, height=H, width=W, context_offsets=(1,), gt="velodyne")
    left, right = dataset[0], dataset[1]
    assert torch.equal(right["image"], left["stereo"].flip(-1)) and torch.equal(right["stereo"], left["image"].flip(-1))
    assert bool(right["mirrored"]) and int(right["camera"]) == 3
    layout = RawLayout(raw_root)
    expected = layout.gt_depth(DRIVE_A, 3, 1, "velodyne")[:, ::-1]
    np.testing.assert_array_equal(right["gt_depth"][0].numpy(), expected)
    # Forward motion stays forward motion in the mirrored world.
    assert float(right["context_pose"][0, 2, 3]) == pytest.approx(-1.0, abs=0.01)


def test_edge_policy_drop_logs_and_clamp_keeps(raw_root, tmp_path, caplog):
    lines = [f"{DRIVE_A} {f} l" for f in range(4)] + [f"{DRIVE_B} {f} l" for f in range(3)]
    split = write_split(tmp_path / "s.txt", lines)
    with caplog.at_level(logging.INFO, logger="superdepth.data.kitti.frames"):
        dropped = KittiRawDataset(raw_root, split, height=H, width=W, context_offsets=(-1, 1), edge_policy="drop")
    assert len(dropped) == 3 and "dropped 4 of 7" in caplog.text
    clamped = KittiRawDataset(raw_root, split, height=H, width=W, context_offsets=(-1, 1), edge_policy="clamp")
    assert len(clamped) == 7
    first = clamped[0]
    assert torch.equal(first["context"][0], first["image"])  # frame 0 has no t-1: clamped to itself
    torch.testing.assert_close(first["context_pose"][0], torch.eye(4), atol=1e-5, rtol=0)


def test_jpeg_images_are_read(tmp_path):
    root = write_raw_tree(tmp_path / "raw", {DRIVE_A: 2}, extension="jpg", oxts=False)
    dataset = KittiRawDataset(
        root, write_split(tmp_path / "s.txt", [f"{DRIVE_A} 1 l"]), height=H, width=W, context_offsets=(-1,)
    )
    sample = dataset[0]
    assert sample["context"].shape == (1, 3, H, W) and "context_pose" not in sample  # no OXTS: no poses


def test_export_gt_round_trip_and_dataset_reads_it(raw_root, tmp_path):
    split = write_split(tmp_path / "test_files.txt", [f"{DRIVE_A} 0 l", f"{DRIVE_B} 2 r"])
    assert main(["--root", str(raw_root), "--split", str(split), "--quiet"]) == 0
    depths = read_gt_npz(tmp_path / "gt_depths.npz")
    layout = RawLayout(raw_root)
    np.testing.assert_array_equal(depths[0], layout.gt_depth(DRIVE_A, 2, 0, "velodyne"))
    np.testing.assert_array_equal(depths[1], layout.gt_depth(DRIVE_B, 3, 2, "velodyne"))
    assert sorted(depths[0][depths[0] > 0].tolist()) == [10.0, 20.0]  # the tree's scans: points at 10 m and 20 m
    dataset = KittiRawDataset(raw_root, split, height=H, width=W, gt=tmp_path / "gt_depths.npz")
    np.testing.assert_array_equal(dataset[0]["gt_depth"][0].numpy(), depths[0])
    # monodepth2's pickled layout is written on request and refused (not unpickled) when read.
    export_gt_depths(raw_root, split, tmp_path / "md2.npz", output_format="monodepth2", progress=False)
    with pytest.raises(ValueError, match="monodepth2"):
        read_gt_npz(tmp_path / "md2.npz")
    # A file from another split is refused.
    other = write_split(tmp_path / "other.txt", [f"{DRIVE_A} 0 l"])
    with pytest.raises(ValueError, match="holds 2 depth maps"):
        KittiRawDataset(raw_root, other, height=H, width=W, gt=tmp_path / "gt_depths.npz")
    assert main(["--root", str(tmp_path / "nowhere"), "--split", str(split), "--quiet"]) == 1


def test_odometry_dataset_and_sequence(odometry_root, tmp_path):
    dataset = KittiOdometryDataset(odometry_root, sequences=["00", "1"], height=H, width=W, context_offsets=(-1, 1))
    assert len(dataset) == 3 + 1  # edge frames dropped
    sample = dataset[0]
    assert sample["drive"] == "00" and int(sample["frame"]) == 1
    np.testing.assert_allclose(sample["context_pose"][1, :3, 3].numpy(), [0.0, 0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(sample["pose"][:3, 3].numpy(), [-0.06, 0.0, 1.0], atol=1e-6)  # camera 2 in world
    sequence = OdometrySequence(odometry_root, 0)
    assert sequence.frames == [0, 1, 2, 3, 4] and sequence.camera_poses(2).shape == (5, 4, 4)
    assert sequence.times()[1] == pytest.approx(0.1)
    split = write_split(tmp_path / "odo.txt", ["0 2 l", "1 1 r"])
    from_split = KittiOdometryDataset(odometry_root, split_file=split, height=H, width=W)
    assert [int(s["camera"]) for s in from_split] == [2, 3]


def test_collate_pads_ground_truth_of_different_sizes():
    samples = [
        {"image": torch.zeros(3, 2, 4), "gt_depth": torch.ones(1, 5, 7), "drive": "a"},
        {"image": torch.ones(3, 2, 4), "gt_depth": 2 * torch.ones(1, 4, 9), "drive": "b"},
    ]
    batch = collate_samples(samples)
    assert batch["gt_depth"].shape == (2, 1, 5, 9) and batch["gt_size"].tolist() == [[5, 7], [4, 9]]
    assert float(batch["gt_depth"][0, 0, :, 7:].abs().sum()) == 0.0 and float(batch["gt_depth"][1, 0, 4].sum()) == 0.0
    assert batch["drive"] == ["a", "b"]


def test_datamodule_batches_for_both_layouts(raw_root, odometry_root, tmp_path):
    split_dir = tmp_path / "splits"
    write_split(split_dir / "train_files.txt", [f"{DRIVE_A} {f} l" for f in range(4)] + [f"{DRIVE_B} 1 r"])
    write_split(split_dir / "val_files.txt", [f"{DRIVE_B} 1 l"])
    write_split(split_dir / "test_files.txt", [f"{DRIVE_A} 0 l", f"{DRIVE_B} 2 l"])
    common = dict(height=H, width=W, batch_size=2, num_workers=0, pin_memory=False)
    raw = KittiDataModule(layout="raw", root=raw_root, split_dir=split_dir, context_offsets=[-1, 1], **common)
    raw.setup("fit")
    batch = next(iter(raw.train_dataloader()))
    assert batch["image"].shape == (2, 3, H, W) and batch["context"].shape == (2, 2, 3, H, W)
    assert batch["context_stereo"].shape == (2, 2, 3, H, W)  # flipping with context needs the partner's frames
    assert batch["K"].shape == (2, 3, 3) and batch["K"].dtype == torch.float32
    assert batch["baseline"].shape == (2,) and batch["context_pose"].shape == (2, 2, 4, 4)
    assert batch["mirrored"].dtype == torch.bool and batch["camera"].dtype == torch.int64
    assert "gt_depth" not in batch and len(batch["drive"]) == 2
    raw.setup("test")
    test = next(iter(raw.test_dataloader()))
    assert test["gt_depth"].shape == (2, 1, 16, 48) and test["gt_size"].tolist() == [[16, 48], [16, 48]]
    assert "context" not in test
    odometry = KittiDataModule(
        layout="odometry",
        root=odometry_root,
        train_sequences=["00"],
        val_sequences=["01"],
        test_sequences=["01"],
        context_offsets=[1],
        **common,
    )
    odometry.setup("fit")
    batch = next(iter(odometry.train_dataloader()))
    assert batch["context"].shape == (2, 1, 3, H, W) and batch["pose"].shape == (2, 4, 4)


def test_datamodule_colour_augments_only_in_training(raw_root, tmp_path):
    split_dir = tmp_path / "splits"
    write_split(split_dir / "train_files.txt", [f"{DRIVE_A} {f} l" for f in range(4)])
    dm = KittiDataModule(
        root=raw_root,
        split_dir=split_dir,
        val_split=None,
        test_split=None,
        height=H,
        width=W,
        batch_size=4,
        num_workers=0,
        pin_memory=False,
        augment={"flip_probability": 0.0, "colour": {"probability": 1.0}},
    )
    batch = next(iter(dm.train_dataloader()))

    class FakeTrainer:
        training = True
        global_rank = 0
        world_size = 1

    assert dm.on_after_batch_transfer(batch, 0) is batch  # no trainer attached: untouched
    dm.trainer = FakeTrainer()
    augmented = dm.on_after_batch_transfer(batch, 0)
    assert not torch.allclose(augmented["image"], batch["image"])
    FakeTrainer.training = False
    assert dm.on_after_batch_transfer(batch, 0) is batch


def test_datamodule_errors_name_paths(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nowhere.*Using KITTI"):
        KittiDataModule(root=tmp_path / "nowhere", split_dir=tmp_path).prepare_data()
    (tmp_path / "kitti").mkdir()
    dm = KittiDataModule(root=tmp_path / "kitti", split_dir=tmp_path / "splits")
    with pytest.raises(FileNotFoundError, match=r"train_files.txt.*split_dir"):
        dm.setup("fit")


def test_worker_seeding_is_deterministic(raw_root, tmp_path):
    split_dir = tmp_path / "splits"
    write_split(split_dir / "train_files.txt", [f"{DRIVE_A} {f % 4} l" for f in range(16)])

    def flips(seed: int) -> list[bool]:
        dm = KittiDataModule(
            root=raw_root,
            split_dir=split_dir,
            val_split=None,
            test_split=None,
            height=H,
            width=W,
            batch_size=4,
            num_workers=2,
            pin_memory=False,
            persistent_workers=False,
            seed=seed,
        )
        return [bool(m) for batch in dm.train_dataloader() for m in batch["mirrored"]]

    first = flips(seed=3)
    assert flips(seed=3) == first and 0 < sum(first) < len(first)
    assert flips(seed=4) != first


def test_a_mid_epoch_resume_with_other_batches_or_processes_says_its_position_is_not_exact(raw_root, tmp_path, caplog):
    from types import SimpleNamespace

    split_dir = tmp_path / "splits"
    write_split(split_dir / "train_files.txt", [f"{DRIVE_A} {f} l" for f in range(4)])

    def module(batch_size):
        return KittiDataModule(root=raw_root, split_dir=split_dir, val_split=None, test_split=None, height=H,
                               width=W, batch_size=batch_size, num_workers=0, pin_memory=False)  # fmt: skip

    progress = SimpleNamespace(current=SimpleNamespace(processed=1))
    written = module(2)
    written.trainer = SimpleNamespace(world_size=1, global_rank=0, fit_loop=SimpleNamespace(
        epoch_loop=SimpleNamespace(batch_progress=progress)))  # fmt: skip
    state = written.state_dict()
    assert state == {"train_batches_processed": 1, "train_batch_per_process": 2, "train_processes": 1}
    same = module(2)
    same.load_state_dict(state)
    with caplog.at_level("WARNING", logger="superdepth.data.datamodule"):
        assert len(list(same.train_dataloader())) == 1  # 4 samples, 1 batch of 2 done: 1 left
    assert "position" not in caplog.text
    other = module(1)
    other.load_state_dict(state)
    with caplog.at_level("WARNING", logger="superdepth.data.datamodule"):
        other.train_dataloader()
    assert "checkpoint was written with 1 of 2" in caplog.text and "repeats or skips some samples" in caplog.text
