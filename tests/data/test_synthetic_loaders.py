"""Acceptance of the KITTI loaders through the synthetic world (rendered in the real KITTI layouts).

The world's files come from the generator; everything here is read back through the real loaders, so a
calibration, resize, flip or pose error in the loaders shows up as a failed warp.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from omegaconf import OmegaConf

from superdepth.config import CONF_DIR
from superdepth.data.datamodule import KittiDataModule
from superdepth.data.kitti.calib import read_odometry_calibration, read_raw_calibration
from superdepth.data.kitti.odometry import KittiOdometryDataset
from superdepth.data.kitti.raw import KittiRawDataset, RawLayout
from superdepth.data.kitti.splits import read_split_file
from superdepth.data.synthetic import ensure_world
from superdepth.geometry.warp import stereo_warp, view_warp

TINY = dict(drives=3, frames=5, width=160, height=48, seed=0, progress=False, odometry=True, odometry_frames=6)
H, W = 40, 128  # a different aspect ratio than the world's 160 x 48, so x and y scale differently


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    return ensure_world(tmp_path_factory.mktemp("synthetic") / "world", **TINY)


@pytest.fixture(scope="module")
def info(world) -> dict:
    return json.loads((world / "world.json").read_text())


def _split(world: Path, name: str) -> Path:
    """A split of the world; ``"all"`` joins train, val and test (more scenes for the photometric checks)."""
    if name == "all":
        path = world.parent / "all_files.txt"
        if not path.exists():
            path.write_text("".join(_split(world, n).read_text() for n in ("train", "val", "test")))
        return path
    return world / "splits" / "synthetic" / f"{name}_files.txt"


def _resized_disparity(
    gt_depth: torch.Tensor, K: torch.Tensor, baseline: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Target disparity (B, 1, H, W) as a fraction of width from raw-resolution depth, and its validity mask."""
    depth = F.interpolate(gt_depth, size=(H, W), mode="nearest")
    valid = depth > 0
    focal = K[:, 0, 0].view(-1, 1, 1, 1)
    disparity = torch.where(valid, focal * baseline.view(-1, 1, 1, 1) / (depth.clamp(min=1e-3) * W), 0.0)
    return disparity, valid


def _stereo_errors(image, stereo, disparity, valid) -> tuple[float, float]:
    """Mean |left - warped right| and |left - right| over valid pixels whose source lies inside the image."""
    warped = stereo_warp(stereo, disparity, direction="right_to_left")
    columns = torch.arange(W).view(1, 1, 1, W)
    mask = valid & (columns - disparity * W >= 0)
    warped_error = (warped - image).abs().mean(1, keepdim=True)[mask].mean()
    unwarped_error = (stereo - image).abs().mean(1, keepdim=True)[mask].mean()
    return float(warped_error), float(unwarped_error)


def test_calibration_gives_the_generators_baseline_and_focal_length(world, info):
    calib = read_raw_calibration(world / "raw" / info["date"])
    assert calib.baseline == pytest.approx(info["baseline_m"], abs=1e-9)
    assert calib.intrinsics(2)[0, 0] == pytest.approx(info["focal_px"], rel=1e-9)
    odometry = read_odometry_calibration(world / "odometry" / "sequences" / "00" / "calib.txt")
    assert odometry.baseline == pytest.approx(info["baseline_m"], abs=1e-9)


def test_stereo_warp_on_loaded_resized_samples(world):
    dataset = KittiRawDataset(world / "raw", _split(world, "all"), height=H, width=W, gt="dense_png")
    batch = torch.utils.data.default_collate([dataset[i] for i in range(len(dataset))])
    disparity, valid = _resized_disparity(batch["gt_depth"], batch["K"], batch["baseline"])
    warped, unwarped = _stereo_errors(batch["image"], batch["stereo"], disparity, valid)
    assert warped < 0.45 * unwarped
    # Disparity from an intrinsics scale off by the resize factor (160 / 128, either way) warps worse.
    for wrong_scale in (W / 160, 160 / W):
        wrong, _ = _stereo_errors(batch["image"], batch["stereo"], disparity * wrong_scale, valid)
        assert warped < 0.85 * wrong


def test_flip_with_swap_and_right_lines_stay_valid_stereo_samples(world):
    layout = RawLayout(world / "raw")
    flipped = KittiRawDataset(world / "raw", _split(world, "all"), height=H, width=W, flip_probability=1.0)
    samples = [flipped[i] for i in range(len(flipped))]
    assert all(bool(s["mirrored"]) and int(s["camera"]) == 3 for s in samples)
    # The target is now the mirrored right image: its disparity is the right camera's, mirrored.
    right_depth = torch.stack(
        [
            torch.from_numpy(layout.gt_depth(s["drive"], 3, int(s["frame"]), "dense_png")[:, ::-1].copy())[None]
            for s in samples
        ]
    )
    batch = torch.utils.data.default_collate(samples)
    disparity, valid = _resized_disparity(right_depth, batch["K"], batch["baseline"])
    warped, unwarped = _stereo_errors(batch["image"], batch["stereo"], disparity, valid)
    assert warped < 0.45 * unwarped
    # The same holds for 'r' split lines (mirrored by the loader), with the loader's own camera-3 ground truth.
    lines = [f"{e.folder} {e.frame} r" for e in read_split_file(_split(world, "all"))]
    right_split = world.parent / "right_files.txt"
    right_split.write_text("\n".join(lines) + "\n")
    right = KittiRawDataset(world / "raw", right_split, height=H, width=W, gt="dense_png")
    right_batch = torch.utils.data.default_collate([right[i] for i in range(len(right))])
    torch.testing.assert_close(right_batch["image"], batch["image"])
    disparity, valid = _resized_disparity(right_batch["gt_depth"], right_batch["K"], right_batch["baseline"])
    assert _stereo_errors(right_batch["image"], right_batch["stereo"], disparity, valid)[0] == pytest.approx(warped)


def _temporal_errors(batch) -> tuple[float, float]:
    depth = F.interpolate(batch["gt_depth"], size=(H, W), mode="nearest")
    with_pose, without = [], []
    for i in range(batch["context"].shape[1]):
        source = batch["context"][:, i]
        warped, valid = view_warp(source, depth.clamp(min=1e-3), batch["context_pose"][:, i], batch["K"])
        identity = torch.eye(4).expand(len(source), 4, 4)
        unwarped, _ = view_warp(source, depth.clamp(min=1e-3), identity, batch["K"])
        mask = (valid > 0) & (depth > 0)
        with_pose.append((warped - batch["image"]).abs().mean(1, keepdim=True)[mask].mean())
        without.append((unwarped - batch["image"]).abs().mean(1, keepdim=True)[mask].mean())
    return float(torch.stack(with_pose).mean()), float(torch.stack(without).mean())


def test_temporal_context_warps_onto_the_target_with_ground_truth_pose(world):
    dataset = KittiRawDataset(
        world / "raw", _split(world, "all"), height=H, width=W, context_offsets=(-1, 1), gt="dense_png"
    )
    batch = torch.utils.data.default_collate([dataset[i] for i in range(len(dataset))])
    assert batch["context_pose"].shape == (len(dataset), 2, 4, 4)
    with_pose, without = _temporal_errors(batch)
    # The floor is the world's sensor noise and per-frame exposure, about 0.025 here.
    assert with_pose < 0.7 * without
    # A pose with half the true translation explains the context clearly worse.
    half = dict(batch, context_pose=batch["context_pose"].clone())
    half["context_pose"][..., :3, 3] *= 0.5
    assert with_pose < 0.85 * _temporal_errors(half)[0]
    # After a flip-with-swap the context of the new target (mirrored right camera) warps just as well.
    flipped = KittiRawDataset(
        world / "raw", _split(world, "all"), height=H, width=W, context_offsets=(-1, 1), flip_probability=1.0
    )
    samples = [flipped[i] for i in range(len(flipped))]
    layout = RawLayout(world / "raw")
    for s in samples:
        s["gt_depth"] = torch.from_numpy(layout.gt_depth(s["drive"], 3, int(s["frame"]), "dense_png")[:, ::-1].copy())[
            None
        ]
    flipped_with_pose, flipped_without = _temporal_errors(torch.utils.data.default_collate(samples))
    assert flipped_with_pose < 0.7 * flipped_without
    # flip_mode=mirror (the pose stage on a frozen depth net) mirrors the left camera's triplet without the swap:
    # no partner images of the context frames are loaded, and the mirrored context warps onto the mirrored target
    # with the mirrored pose just as well.
    mirrored = KittiRawDataset(
        world / "raw",
        _split(world, "all"),
        height=H,
        width=W,
        context_offsets=(-1, 1),
        flip_probability=1.0,
        flip_mode="mirror",
    )
    assert not mirrored.context_stereo and flipped.context_stereo
    samples = [mirrored[i] for i in range(len(mirrored))]
    assert all(bool(s["mirrored"]) and int(s["camera"]) == 2 and "context_stereo" not in s for s in samples)
    torch.testing.assert_close(samples[0]["image"], dataset[0]["image"].flip(-1))
    for s in samples:
        s["gt_depth"] = torch.from_numpy(layout.gt_depth(s["drive"], 2, int(s["frame"]), "dense_png")[:, ::-1].copy())[
            None
        ]
    mirrored_with_pose, mirrored_without = _temporal_errors(torch.utils.data.default_collate(samples))
    assert mirrored_with_pose < 0.7 * mirrored_without
    assert mirrored_with_pose == pytest.approx(with_pose, rel=0.1)
    with pytest.raises(ValueError, match="flip_mode"):
        KittiRawDataset(world / "raw", _split(world, "all"), height=H, width=W, flip_mode="swapped")


def test_odometry_poses_agree_with_raw_oxts_poses(world, info):
    """Two independent pose sources: poses/XX.txt (camera 0, odometry) and OXTS + calibration chain (raw)."""
    sequence, drive = "00", info["odometry_sequences"]["00"]
    odometry = KittiOdometryDataset(world / "odometry", sequences=[sequence], height=H, width=W, context_offsets=(1,))
    split = world.parent / "drive_files.txt"
    split.write_text("".join(f"{info['date']}/{drive} {int(s['frame'])} l\n" for s in odometry))
    raw = KittiRawDataset(world / "raw", split, height=H, width=W, context_offsets=(1,))
    for a, b in zip(odometry, raw):
        torch.testing.assert_close(a["image"], b["image"])
        torch.testing.assert_close(a["context_pose"], b["context_pose"], atol=1e-4, rtol=0)


def test_velodyne_camera_z_agrees_with_dense_depth(world, info):
    layout = RawLayout(world / "raw")
    errors = {0: [], 1: []}
    offsets = []
    for entry in read_split_file(_split(world, "test")):
        dense = layout.gt_depth(entry.folder, 2, entry.frame, "dense_png")
        camera_z = layout.gt_depth(entry.folder, 2, entry.frame, "velodyne", vel_depth=False)
        velodyne_x = layout.gt_depth(entry.folder, 2, entry.frame, "velodyne", vel_depth=True)
        assert (camera_z > 0).sum() > 500
        for shift in errors:
            # The standard export's round(u) - 1 on the world's 1-based calibration lands on the dense map's
            # own pixel (shift 0); a one-pixel shifted map is the control.
            reference = np.zeros_like(dense)
            reference[: dense.shape[0] - shift, : dense.shape[1] - shift] = dense[shift:, shift:]
            both = (camera_z > 0) & (reference > 0)
            errors[shift].append(np.abs(camera_z[both] - reference[both]) / reference[both])
        offsets.append((velodyne_x - camera_z)[camera_z > 0])
    medians = {shift: float(np.median(np.concatenate(e))) for shift, e in errors.items()}
    assert medians[0] < 0.01 and medians[1] > 2 * medians[0]
    # vel_depth=True is the velodyne's forward distance: camera z plus the ~0.27 m lidar-to-camera offset.
    assert float(np.median(np.concatenate(offsets))) == pytest.approx(0.27, abs=0.04)


def _compose(name: str, overrides: dict) -> KittiDataModule:
    """Instantiate the data group ``name`` as Hydra composes it (with the data configs it inherits), with overrides."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        config = compose("train", overrides=[f"data={name}"]).data
    for key, value in overrides.items():
        OmegaConf.update(config, key, value, force_add=True)
    return instantiate(config, _convert_="all")


@pytest.mark.parametrize("name", ["synthetic", "kitti_odometry"])
def test_datamodule_from_config_yields_documented_batches(world, info, name):
    if name == "synthetic":
        overrides = {"world_root": str(world), "world": TINY, "height": H, "width": W}
    else:
        overrides = {
            "root": str(world / "odometry"),
            "train_sequences": ["00"],
            "val_sequences": ["01"],
            "test_sequences": ["01"],
            "height": H,
            "width": W,
        }
    dm = _compose(name, {"batch_size": 2, "num_workers": 0, "pin_memory": False, **overrides})
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    B, N = 2, len(dm.context_offsets)
    expected = {
        "image": (B, 3, H, W),
        "stereo": (B, 3, H, W),
        "K": (B, 3, 3),
        "baseline": (B,),
        "frame": (B,),
        "camera": (B,),
        "mirrored": (B,),
        "index": (B,),
        "pose": (B, 4, 4),
    }
    if N:
        expected.update({"context": (B, N, 3, H, W), "context_pose": (B, N, 4, 4)})
    for key, shape in expected.items():
        assert tuple(batch[key].shape) == shape, key
    assert (
        batch["image"].dtype == torch.float32
        and 0.0 <= float(batch["image"].min()) <= float(batch["image"].max()) <= 1.0
    )
    assert batch["frame"].dtype == torch.int64 and batch["mirrored"].dtype == torch.bool
    assert isinstance(batch["drive"], list) and len(batch["drive"]) == B
    assert torch.allclose(batch["baseline"], torch.full((B,), info["baseline_m"]))
    if name == "synthetic":
        dm.setup("test")
        test = next(iter(dm.test_dataloader()))
        assert test["gt_depth"].shape[-2:] == (48, 160) and test["gt_size"].dtype == torch.int64
