"""Split lines of the right camera (``r``) are scored in that camera's own image, as the left ones are.

The data loader mirrors a right-camera sample (so that its stereo partner lies on its right, as training wants);
the scores must not see that: a prediction file holds maps of the images as they are on disk, and the Garg /
Eigen crops are regions of the camera's image, not of its mirror (the Garg crop is asymmetric by one column).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from superdepth.config import CONF_DIR
from superdepth.data.datamodule import collate_samples
from superdepth.data.kitti.export_gt import export_gt_depths
from superdepth.data.kitti.raw import KittiRawDataset
from superdepth.metrics.depth import DepthMetrics, garg_crop_mask
from superdepth.system import SuperDepthModule

from helpers.kitti_tree import write_raw_tree, write_split

DATE = "2011_09_26"
DRIVE = f"{DATE}/{DATE}_drive_0001_sync"
GT_W, GT_H = 48, 16  # the tree's image size (write_raw_tree's default)
LINES = [f"{DRIVE} 0 r", f"{DRIVE} 1 l", f"{DRIVE} 1 r"]


def _asymmetric_depth(frame: int, camera: int) -> np.ndarray:
    """(GT_H, GT_W) metres that change along the width (so a mirrored map differs), different per image."""
    columns = np.arange(GT_W, dtype=np.float32)
    return np.broadcast_to(5.0 + 0.5 * columns + frame + 3.0 * (camera - 2), (GT_H, GT_W)).copy()


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> tuple[Path, Path, Path]:
    """A raw tree, a test split with right- and left-camera lines, and its GT file of asymmetric maps."""
    folder = tmp_path_factory.mktemp("right_lines")
    root = write_raw_tree(folder / "raw", {DRIVE: 2}, oxts=False)
    split_dir = folder / "splits"
    write_split(split_dir / "test_files.txt", LINES)
    gt = export_gt_depths(root, split_dir / "test_files.txt", folder / "gt.npz", progress=False)
    with np.load(gt, allow_pickle=False) as npz:
        arrays = {name: npz[name] for name in npz.files}
    for index, line in enumerate(LINES):
        _, frame, side = line.split()
        arrays[f"depth_{index:05d}"] = _asymmetric_depth(int(frame), 2 if side == "l" else 3)
    np.savez_compressed(gt, **arrays)
    return root, split_dir, gt


def _evaluate(tree, output_dir: Path, predictions: Path) -> dict:
    from superdepth.evaluation.depth import evaluate_depth

    root, split_dir, gt = tree
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(
            "eval",
            overrides=[
                "data=kitti_eigen",
                f"data.root={root}",
                f"data.split_dir={split_dir}",
                f"data.gt={gt}",
                "data.height=16",
                "data.width=48",
                f"predictions={predictions}",
                "predictions_kind=depth",
                f"output_dir={output_dir}",
                "progress_bar=false",
                "num_workers=0",
                "per_image=true",
            ],
        )
    return evaluate_depth(cfg)


def test_a_prediction_file_of_the_images_on_disk_scores_zero_on_right_camera_lines(tree, tmp_path):
    # The true depth of each image as it is on disk: a method that predicts perfectly.
    maps = {}
    for index, line in enumerate(LINES):
        _, frame, side = line.split()
        maps[f"depth_{index:05d}"] = _asymmetric_depth(int(frame), 2 if side == "l" else 3)
    np.savez(tmp_path / "pred.npz", **maps)
    result = _evaluate(tree, tmp_path / "out", tmp_path / "pred.npz")
    assert result["metrics"]["num_images"] == 3
    assert result["metrics"]["abs_rel"] == pytest.approx(0.0, abs=1e-7)
    assert result["metrics"]["a1"] == 1.0


def _module_stub(disparity: torch.Tensor) -> SimpleNamespace:
    return SimpleNamespace(predict_disparity=lambda image: disparity)


def test_the_crop_of_a_right_camera_line_is_the_region_of_its_own_image(tree):
    """Ground truth only in the two columns just outside the Garg crop: nothing to score, on either camera.

    Mirrored, the column right of the crop (46 of 48) would land inside it (column 1) and be scored."""
    root, split_dir, _ = tree
    columns = torch.nonzero(garg_crop_mask(GT_H, GT_W).any(dim=0))[:, 0]
    left, right = int(columns[0]) - 1, int(columns[-1]) + 1
    assert (left, right) == (0, 46)
    for line in (f"{DRIVE} 0 r", f"{DRIVE} 0 l"):
        split = write_split(split_dir.parent / f"one_{line[-1]}.txt", [line])
        sample = KittiRawDataset(root, split, height=16, width=48, gt="velodyne")[0]
        gt = torch.zeros(1, GT_H, GT_W)
        gt[..., left] = gt[..., right] = 10.0
        sample["gt_depth"] = gt.flip(-1) if bool(sample["mirrored"]) else gt  # as the loader delivers it
        batch = collate_samples([sample])
        # Any finite prediction: only which pixels count matters here.
        disparity = torch.full((1, 1, 16, 48), 0.1)
        metric = DepthMetrics(crop="garg", per_image=True)
        SuperDepthModule.update_depth_metrics(_module_stub(disparity), metric, batch)
        assert (int(metric.num_images), int(metric.num_skipped)) == (0, 1), line


def test_the_scored_depth_of_a_right_camera_line_is_unmirrored_before_the_crop(tree):
    """A prediction right in the camera's own crop and wrong outside it scores zero."""
    root, split_dir, _ = tree
    split = write_split(split_dir.parent / "right.txt", [f"{DRIVE} 1 r"])
    sample = KittiRawDataset(root, split, height=16, width=48, gt="velodyne")[0]
    assert bool(sample["mirrored"])
    true = torch.from_numpy(_asymmetric_depth(1, 3))[None]
    sample["gt_depth"] = true.flip(-1)  # the loader's mirrored view of it
    batch = collate_samples([sample])
    crop = garg_crop_mask(GT_H, GT_W)
    focal_px, baseline = float(batch["K"][0, 0, 0]), float(batch["baseline"][0])
    # The net sees the mirrored image, so it predicts the mirrored map: right inside the camera's own crop.
    depth = torch.where(crop, true, 2.0 * true)
    disparity = (focal_px * baseline / (depth.flip(-1) * GT_W))[None]  # a fraction of the width
    metric = DepthMetrics(crop="garg")
    SuperDepthModule.update_depth_metrics(_module_stub(disparity), metric, batch)
    assert float(metric.compute()["abs_rel"]) == pytest.approx(0.0, abs=1e-6)
