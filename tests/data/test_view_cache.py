"""The decoded-view cache (data.view_cache_mb): identical samples, files read once, budget, per-process copies."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from PIL import Image

from superdepth.data.datamodule import KittiDataModule
from superdepth.data.kitti.raw import KittiRawDataset
from superdepth.data.view_cache import ViewCache

from helpers.kitti_tree import write_raw_tree, write_split

DRIVE = "2011_09_26/2011_09_26_drive_0001_sync"
H, W = 8, 24


def _assert_same_sample(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key, value in a.items():
        if isinstance(value, torch.Tensor):
            assert value.dtype == b[key].dtype and torch.equal(value, b[key]), key
        else:
            assert value == b[key], key


@pytest.fixture()
def raw_root(tmp_path):
    root = write_raw_tree(tmp_path / "raw", {DRIVE: 4})
    # Camera 3 gets its own principal point, so the two cameras' K at the training size differ.
    calib = root / DRIVE.split("/")[0] / "calib_cam_to_cam.txt"
    lines = calib.read_text().splitlines()
    for i, line in enumerate(lines):
        if line.startswith("P_rect_03:"):
            values = [float(v) for v in line.split()[1:]]
            values[2] += 3.0  # cx + 3 px (P[0, 2]; P[0, 3] keeps the baseline)
            lines[i] = "P_rect_03: " + " ".join(f"{v:.6e}" for v in values)
    calib.write_text("\n".join(lines) + "\n")
    return root


def test_cached_samples_equal_decoded_ones_and_files_are_read_once(raw_root, tmp_path):
    split = write_split(tmp_path / "s.txt", [f"{DRIVE} 1 l", f"{DRIVE} 2 r", f"{DRIVE} 1 r"])
    options = dict(height=H, width=W, context_offsets=(-1, 1), context_stereo=True)
    plain = KittiRawDataset(raw_root, split, **options)
    cached = KittiRawDataset(raw_root, split, view_cache_mb=1, **options)
    expected = [plain[i] for i in range(len(plain))]
    first = [cached[i] for i in range(len(cached))]
    for a, b in zip(expected, first):
        _assert_same_sample(a, b)
    # Every view of the drive's frames 0-3 is now cached: overwrite the images on disk, the cached dataset keeps
    # returning what it decoded, a fresh dataset sees the new pixels.
    for camera in (2, 3):
        for frame in range(4):
            path = raw_root / DRIVE / f"image_0{camera}" / "data" / f"{frame:010d}.png"
            Image.fromarray(np.full((16, 48, 3), 7, dtype=np.uint8)).save(path)
    for i, sample in enumerate(expected):
        _assert_same_sample(sample, cached[i])
    fresh = KittiRawDataset(raw_root, split, **options)[0]["image"]
    assert torch.allclose(fresh, torch.full_like(fresh, 7 / 255))


def test_right_camera_target_gets_its_own_intrinsics_after_its_partner_load(raw_root, tmp_path):
    # Frame 1 l loads camera 3 as its partner (with camera 2's raw K); the r line then uses camera 3 as target.
    split = write_split(tmp_path / "s.txt", [f"{DRIVE} 1 l", f"{DRIVE} 1 r"])
    plain = KittiRawDataset(raw_root, split, height=H, width=W)
    cached = KittiRawDataset(raw_root, split, height=H, width=W, view_cache_mb=1)
    cached[0]
    right = cached[1]
    assert torch.equal(right["K"], plain[1]["K"]) and not torch.equal(plain[1]["K"], plain[0]["K"])


def test_budget_limits_what_is_kept_and_pickling_drops_the_views():
    cache = ViewCache(budget_mb=2 * 3 * 8 * 24 / 2**20)  # room for two 8x24 views
    views = [torch.full((3, 8, 24), i, dtype=torch.uint8) for i in range(3)]
    assert [cache.put(("d", 2, i), v) for i, v in enumerate(views)] == [True, True, False]
    assert len(cache) == 2 and cache.used_bytes == 2 * views[0].numel()
    assert torch.equal(cache.get(("d", 2, 1)), views[1]) and cache.get(("d", 2, 2)) is None
    copy = pickle.loads(pickle.dumps(cache))
    assert len(copy) == 0 and copy.budget_bytes == cache.budget_bytes
    assert not ViewCache(0).put("k", views[0]) and ViewCache(0).get("k") is None
    with pytest.raises(TypeError, match="8-bit"):
        cache.put("f", views[0].float())


@pytest.mark.parametrize("bad", [-1, True, "big", float("nan")])
def test_bad_budget_names_the_key(bad, raw_root):
    with pytest.raises(ValueError, match="view_cache_mb"):
        ViewCache(bad, key="data.view_cache_mb")
    with pytest.raises(ValueError, match="data.view_cache_mb"):
        KittiDataModule(layout="raw", root=raw_root, view_cache_mb=bad)


def test_datamodule_passes_the_budget_to_training_and_validation_only(raw_root, tmp_path):
    split_dir = tmp_path / "splits"
    for name in ("train", "val", "test"):
        write_split(split_dir / f"{name}_files.txt", [f"{DRIVE} 1 l", f"{DRIVE} 2 l"])
    module = KittiDataModule(
        layout="raw", root=raw_root, split_dir=split_dir, height=H, width=W, num_workers=0, gt=None, view_cache_mb=4
    )
    module.setup()
    budgets = {name: dataset._views.budget_mb for name, dataset in module.datasets.items()}
    assert budgets == {"train": 4.0, "val": 4.0, "test": 0.0}
