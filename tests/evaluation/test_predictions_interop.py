"""``predictions=`` interop: monodepth2's ``.npy`` of disparities, stacked and keyed ``.npz``, the alignments.

The acceptance test scores a monodepth2-style ``.npy`` (disparities below the GT resolution) through the CLI
and checks it against the equivalent keyed ``.npz`` of depths and against a transcription of monodepth2's own
``evaluate_depth.py`` loop (cv2.resize of the disparity, 1 / disparity, median scaling, clip, errors).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from superdepth.config import CONF_DIR
from superdepth.errors import ConfigError, DataError
from superdepth.metrics.depth import DEPTH_ERROR_NAMES, DepthMetrics, garg_crop_mask

from helpers.kitti_tree import write_raw_tree, write_split
from helpers.runs import tiny_world_overrides

WORLD = tiny_world_overrides(None)  # the world root is given per test


@pytest.fixture(scope="module")
def world_root(tiny_world) -> Path:
    return tiny_world


@pytest.fixture(scope="module")
def gts(world_root) -> list[np.ndarray]:
    """The tiny world's test ground truths, (H, W) float32 metres in split order (0 = no measurement)."""
    import hydra

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=["resolution=128x64", f"data.world_root={world_root}", *WORLD])
    datamodule = hydra.utils.instantiate(cfg.data)
    datamodule.setup("test")
    dataset = datamodule.datasets["test"]
    return [dataset[i]["gt_depth"][0].numpy() for i in range(len(dataset))]


def _overrides(world_root: Path, output_dir: Path, *extra: str) -> list[str]:
    return [
        "data=synthetic",
        f"data.world_root={world_root}",
        *WORLD,
        f"output_dir={output_dir}",
        "progress_bar=false",
        *extra,
    ]


def _evaluate(world_root: Path, output_dir: Path, *extra: str) -> dict:
    """``evaluate_depth`` in-process (the CLI's start-up is a few seconds; these tests need its logic only)."""
    from superdepth.evaluation.depth import evaluate_depth

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=_overrides(world_root, output_dir, *extra))
    return evaluate_depth(cfg)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "superdepth.evaluate", *args],
        capture_output=True,
        text=True,
        env=dict(os.environ),
        timeout=300,
    )


def _disparity(gt: np.ndarray, c: float = 1.0) -> np.ndarray:
    """c / gt where measured; 1 / 80 m elsewhere (those pixels are masked, the value only has to be valid)."""
    return np.where(gt > 0, c / np.where(gt > 0, gt, 1.0), c / 80.0).astype(np.float64)


def _half_resolution(image: np.ndarray) -> np.ndarray:
    """(H, W) -> (H // 2, W // 2) by 2x2 block means: a disparity below the GT resolution, as a network gives."""
    height, width = image.shape[0] // 2 * 2, image.shape[1] // 2 * 2
    return image[:height, :width].reshape(height // 2, 2, width // 2, 2).mean(axis=(1, 3))


def _cv2_resize_linear(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """cv2.resize(image, (width, height)) with its default INTER_LINEAR, written out (cv2 is not a dependency).

    OpenCV's float path: source x = (dst + 0.5) * in / out - 0.5, floored, clamped to the borders.
    """

    def taps(size_in: int, size_out: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        source = (np.arange(size_out) + 0.5) * size_in / size_out - 0.5
        low = np.floor(source).astype(np.int64)
        frac = source - low
        frac[low < 0], low[low < 0] = 0.0, 0
        high_end = low >= size_in - 1
        frac[high_end], low[high_end] = 0.0, size_in - 1
        return low, np.minimum(low + 1, size_in - 1), frac

    y0, y1, fy = taps(image.shape[0], height)
    x0, x1, fx = taps(image.shape[1], width)
    rows = image[y0] * (1 - fy)[:, None] + image[y1] * fy[:, None]
    return rows[:, x0] * (1 - fx)[None] + rows[:, x1] * fx[None]


def _monodepth2_reference(gts: list[np.ndarray], pred_disps: np.ndarray) -> dict[str, float]:
    """monodepth2's evaluate_depth.py, eigen split, median scaling (Godard et al., ICCV 2019), transcribed."""
    min_depth, max_depth = 1e-3, 80.0
    errors = []
    for gt_depth, pred_disp in zip(gts, pred_disps):
        gt_height, gt_width = gt_depth.shape
        pred_depth = 1 / _cv2_resize_linear(pred_disp, gt_height, gt_width)
        mask = np.logical_and(gt_depth > min_depth, gt_depth < max_depth)
        mask = np.logical_and(mask, garg_crop_mask(gt_height, gt_width).numpy())
        pred_depth, gt = pred_depth[mask], gt_depth[mask].astype(np.float64)
        pred_depth *= np.median(gt) / np.median(pred_depth)
        pred_depth = np.clip(pred_depth, min_depth, max_depth)
        thresh = np.maximum(gt / pred_depth, pred_depth / gt)
        errors.append(
            [
                np.mean(np.abs(gt - pred_depth) / gt),
                np.mean((gt - pred_depth) ** 2 / gt),
                np.sqrt(np.mean((gt - pred_depth) ** 2)),
                np.sqrt(np.mean((np.log(gt) - np.log(pred_depth)) ** 2)),
                np.mean(thresh < 1.25),
                np.mean(thresh < 1.25**2),
                np.mean(thresh < 1.25**3),
            ]
        )
    return dict(zip(DEPTH_ERROR_NAMES, np.mean(errors, axis=0)))


# ---- acceptance: monodepth2's .npy scores as the equivalent .npz and as monodepth2 itself --------------------------


def test_monodepth2_npy_scores_like_the_equivalent_npz_through_the_cli(world_root, gts, tmp_path):
    # Sigmoid-like disparities at half the GT resolution, scaled as monodepth2's disp_to_depth leaves them
    # (about 1 / depth); smooth in x so that resizing disparity and resizing depth give different numbers.
    disps = np.stack([_half_resolution(_disparity(gt, 0.37)) for gt in gts]).astype(np.float32)
    npy = tmp_path / "disps_eigen_split.npy"
    np.save(npy, disps)
    npz = tmp_path / "depths.npz"
    depths = {
        f"depth_{i:05d}": 1 / _cv2_resize_linear(d.astype(np.float64), *gt.shape)
        for i, (d, gt) in enumerate(zip(disps, gts))
    }
    np.savez_compressed(npz, **depths)
    results = {}
    for name, path, kind in (("npy", npy, "disparity"), ("npz", npz, "depth")):
        out = tmp_path / name
        result = _cli(
            *_overrides(world_root, out), f"predictions={path}", f"predictions_kind={kind}", "alignment=median"
        )
        assert result.returncode == 0, result.stderr[-3000:]
        results[name] = json.loads((out / "depth_metrics.json").read_text())
    reference = _monodepth2_reference(gts, disps.astype(np.float64))
    for key in DEPTH_ERROR_NAMES:
        assert results["npy"]["metrics"][key] == pytest.approx(results["npz"]["metrics"][key], rel=1e-6, abs=1e-9)
        assert results["npy"]["metrics"][key] == pytest.approx(reference[key], rel=1e-6, abs=1e-9)
    assert results["npy"]["metrics"]["num_images"] == len(gts)
    # Not a vacuous comparison: resizing the depth instead of the disparity changes abs_rel.
    depth_resized = _evaluate(
        world_root, tmp_path / "depth_resized", f"predictions={npy}", "predictions_kind=depth", "alignment=median"
    )
    assert depth_resized["metrics"]["abs_rel"] != pytest.approx(reference["abs_rel"], rel=1e-6)
    assert results["npy"]["protocol"]["alignment"] == "median"
    assert results["npy"]["protocol"]["median_scaling"] is True
    assert results["npy"]["predictions"] == {"kind": "disparity", "pred_depth_scale": 1.0, "stacked": True}


def test_stacked_layouts_all_score_the_same(world_root, gts, tmp_path):
    disps = np.stack([_half_resolution(_disparity(gt, 2.0)) for gt in gts])
    files = {
        "npy_3d": (tmp_path / "a.npy", lambda p: np.save(p, disps)),
        "npy_4d": (tmp_path / "b.npy", lambda p: np.save(p, disps[:, None])),
        "npz_one_key": (tmp_path / "c.npz", lambda p: np.savez(p, disp=disps)),
        "npz_one_key_4d": (tmp_path / "d.npz", lambda p: np.savez(p, pred_disps=disps[:, None])),
    }
    metrics = {}
    for name, (path, write) in files.items():
        write(path)
        # predictions_kind left null: a stacked array is read as disparity.
        result = _evaluate(world_root, tmp_path / name, f"predictions={path}", "alignment=median")
        assert result["predictions"]["kind"] == "disparity"
        metrics[name] = result["metrics"]
    for name in files:
        for key in DEPTH_ERROR_NAMES:
            assert metrics[name][key] == pytest.approx(metrics["npy_3d"][key], rel=1e-12), (name, key)


# ---- known answers ---------------------------------------------------------------------------------------------------


def test_depth_equal_to_the_ground_truth_scores_zero(world_root, gts, tmp_path):
    path = tmp_path / "gt.npy"
    np.save(path, np.stack(gts))
    metrics = _evaluate(world_root, tmp_path / "out", f"predictions={path}", "predictions_kind=depth")["metrics"]
    assert metrics["abs_rel"] == pytest.approx(0.0, abs=1e-7)
    assert metrics["rmse"] == pytest.approx(0.0, abs=1e-6)
    assert metrics["a1"] == 1.0


def test_disparity_c_over_gt_with_median_alignment_scores_zero(world_root, gts, tmp_path, caplog):
    path = tmp_path / "disp.npy"
    np.save(path, np.stack([_disparity(gt, 0.25) for gt in gts]))
    with caplog.at_level("INFO", logger="superdepth.evaluation.depth"):
        result = _evaluate(world_root, tmp_path / "out", f"predictions={path}", "median_scaling=true")
    assert "read as disparity (predictions_kind=null)" in caplog.text
    assert result["metrics"]["abs_rel"] == pytest.approx(0.0, abs=1e-7)
    # depth = 1 / disparity = gt / 0.25: the ratio median(gt) / median(pred) is 0.25.
    assert result["metrics"]["ratio_median"] == pytest.approx(0.25, rel=1e-6)
    assert result["protocol"]["alignment"] == "median"


def test_stereo_disparity_with_a_given_scale_is_metric(world_root, gts, tmp_path):
    # monodepth2's stereo models: depth = 5.4 / disparity, no alignment.
    path = tmp_path / "disp.npy"
    np.save(path, np.stack([_disparity(gt, 5.4) for gt in gts]))
    result = _evaluate(world_root, tmp_path / "out", f"predictions={path}", "pred_depth_scale=5.4")
    assert result["metrics"]["abs_rel"] == pytest.approx(0.0, abs=1e-7)
    assert "ratio_median" not in result["metrics"]
    assert result["protocol"]["alignment"] == "none"
    wrong_scale = _evaluate(world_root, tmp_path / "out2", f"predictions={path}", "pred_depth_scale=2.7")
    assert wrong_scale["metrics"]["abs_rel"] == pytest.approx(0.5, rel=1e-6)


def test_lsq_scale_recovers_a_known_scale(world_root, gts, tmp_path):
    path = tmp_path / "depth.npz"
    np.savez(path, **{f"depth_{i:05d}": 3.0 * gt for i, gt in enumerate(gts)})
    result = _evaluate(world_root, tmp_path / "out", f"predictions={path}", "alignment=lsq_scale")
    assert result["metrics"]["abs_rel"] == pytest.approx(0.0, abs=1e-7)
    assert result["metrics"]["ratio_median"] == pytest.approx(1 / 3, rel=1e-6)
    assert result["protocol"] == {
        "crop": "garg",
        "min_depth": 1e-3,
        "max_depth": 80.0,
        "median_scaling": False,
        "alignment": "lsq_scale",
        "post_process": False,
        "split": "test",
    }
    assert result["predictions"]["kind"] == "depth"  # depth_00000 ... keys, kind left null


def test_lsq_scale_shift_recovers_an_affine_disparity(world_root, gts, tmp_path):
    # 0.5 / gt + 0.02: affine in inverse depth, which no scale alone undoes.
    path = tmp_path / "disp.npy"
    np.save(path, np.stack([_disparity(gt, 0.5) + 0.02 for gt in gts]))
    shifted = _evaluate(world_root, tmp_path / "a", f"predictions={path}", "alignment=lsq_scale_shift")
    assert shifted["metrics"]["abs_rel"] == pytest.approx(0.0, abs=1e-6)
    median = _evaluate(world_root, tmp_path / "b", f"predictions={path}", "alignment=median")
    assert median["metrics"]["abs_rel"] > 0.05


# ---- the alignments in the metric ------------------------------------------------------------------------------------


def test_lsq_scale_is_the_least_squares_fit_in_inverse_depth():
    generator = torch.Generator().manual_seed(3)
    gt = torch.rand(1, 1, 16, 32, generator=generator, dtype=torch.float64) * 60 + 2
    pred = gt * 0.5 * torch.exp(0.3 * torch.randn(gt.shape, generator=generator, dtype=torch.float64))
    metric = DepthMetrics(crop=None, alignment="lsq_scale")
    metric.update(pred, gt)
    result = metric.compute()
    x, y = (1 / pred).flatten().numpy(), (1 / gt).flatten().numpy()
    scale = np.sum(x * y) / np.sum(x * x)  # argmin_s sum (s x - y)^2
    aligned = np.clip(pred.flatten().numpy() / scale, 1e-3, 80.0)
    g = gt.flatten().numpy()
    assert float(result["abs_rel"]) == pytest.approx(np.mean(np.abs(g - aligned) / g), rel=1e-10)
    assert float(result["ratio_median"]) == pytest.approx(1 / scale, rel=1e-6)
    # A fit in depth instead (sum p g / sum p^2) is a different scale on noisy data: the test tells them apart.
    p = pred.flatten().numpy()
    assert np.sum(p * g) / np.sum(p * p) != pytest.approx(1 / scale, rel=1e-3)


def test_lsq_scale_shift_is_midas_least_squares_with_the_disparity_cap():
    # Predicted disparities x; the GT's y = 1 / gt is about x - 0.1, so the far pixel's aligned disparity
    # s x + t falls below 1 / max_depth and is capped there (80 m) rather than inverted to a negative depth.
    x = np.array([1.0, 0.5, 0.3, 0.01])
    y = np.array([0.9, 0.41, 0.2, 1 / 70])
    metric = DepthMetrics(crop=None, alignment="lsq_scale_shift")
    metric.update(torch.from_numpy(1 / x).reshape(1, 1, 1, 4), torch.from_numpy(1 / y).reshape(1, 1, 1, 4))
    result = metric.compute()
    scale, shift = np.polyfit(x, y, 1)  # an independent least-squares fit of y ~ s x + t
    assert scale * x[-1] + shift < 1 / 80  # the cap is exercised
    aligned = np.clip(1 / np.maximum(scale * x + shift, 1 / 80), 1e-3, 80.0)
    assert float(result["abs_rel"]) == pytest.approx(np.mean(np.abs(1 / y - aligned) * y), rel=1e-10)
    assert "ratio_median" not in result


def test_alignment_names_and_the_median_scaling_alias():
    from superdepth.evaluation.depth import ALIGNMENTS
    from superdepth.metrics.depth import ALIGNMENT_NAMES

    assert ALIGNMENTS == ALIGNMENT_NAMES  # the CLI's copy, kept off torchmetrics' import
    assert DepthMetrics(median_scaling=True).alignment == "median"
    assert DepthMetrics(alignment="median").median_scaling is True
    assert DepthMetrics().alignment == "none" and DepthMetrics().median_scaling is False
    with pytest.raises(ValueError, match="contradicts"):
        DepthMetrics(median_scaling=True, alignment="lsq_scale")
    with pytest.raises(ValueError, match="unknown alignment"):
        DepthMetrics(alignment="mean")
    with pytest.raises(ValueError, match="positive depths"):
        DepthMetrics(crop=None, alignment="lsq_scale").update(torch.zeros(1, 1, 2, 2), torch.ones(1, 1, 2, 2))


# ---- refusals --------------------------------------------------------------------------------------------------------


def test_wrong_number_of_maps_is_refused_through_the_cli_with_the_file_named(world_root, gts, tmp_path):
    path = tmp_path / "short.npy"
    np.save(path, np.stack([_disparity(gt) for gt in gts[:-1]]))
    result = _cli(*_overrides(world_root, tmp_path / "out"), f"predictions={path}", "alignment=median")
    assert result.returncode == 2, result.stderr[-3000:]
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("superdepth-eval: error: ") and str(path) in last
    assert f"{len(gts) - 1} maps for the {len(gts)} lines of the split ({len(gts)} test images)" in last
    assert not (tmp_path / "out" / "depth_metrics.json").exists()


def test_a_split_with_dropped_lines_still_needs_one_map_per_line(tmp_path):
    """Lines whose context falls outside the drive are not scored, but keep their map: no more, no fewer."""
    from superdepth.data.kitti.raw import KittiRawDataset
    from superdepth.evaluation.prediction_files import PredictionsFile, check_prediction_count

    drive = "2011_09_26/2011_09_26_drive_0001_sync"
    root = write_raw_tree(tmp_path / "raw", {drive: 3}, oxts=False)
    # Frame 2 is the drive's last: its context frame 3 does not exist, so the line is dropped.
    split = write_split(tmp_path / "test_files.txt", [f"{drive} 0 l", f"{drive} 2 l", f"{drive} 1 l"])
    dataset = KittiRawDataset(root, split, height=16, width=48, context_offsets=[1])
    assert len(dataset) == 2 and dataset.num_split_lines == 3
    for count in (2, 3, 4):
        path = tmp_path / f"pred{count}.npz"
        np.savez(path, **{f"depth_{i:05d}": np.ones((16, 48), np.float32) for i in range(count)})
        with PredictionsFile(path) as predictions:
            if count == 3:
                check_prediction_count(predictions, dataset)
                continue
            expected = rf"{count} maps for the 3 lines of the split, 1 of them dropped from scoring \(2 test images\)"
            with pytest.raises(DataError, match=expected):
                check_prediction_count(predictions, dataset)


def test_disparity_without_a_scale_or_an_alignment_is_refused(world_root, gts, tmp_path):
    path = tmp_path / "disp.npy"
    np.save(path, np.stack([_disparity(gt) for gt in gts]))
    with pytest.raises(ConfigError, match=r"no metric scale.*alignment=median.*pred_depth_scale"):
        _evaluate(world_root, tmp_path / "out", f"predictions={path}")


@pytest.mark.parametrize("layout", ["npy", "npz_keys"])
def test_non_finite_values_are_refused_with_the_map_named(world_root, gts, tmp_path, layout):
    maps = [gt.astype(np.float64) for gt in gts]
    maps[1] = maps[1].copy()
    maps[1][3, 5] = np.inf
    if layout == "npy":
        path, named = tmp_path / "pred.npy", "map 1"
        np.save(path, np.stack(maps))
    else:
        path, named = tmp_path / "pred.npz", "key depth_00001"
        np.savez(path, **{f"depth_{i:05d}": m for i, m in enumerate(maps)})
    with pytest.raises(DataError, match=f"{named}: 1 non-finite values") as error:
        _evaluate(world_root, tmp_path / "out", f"predictions={path}", "predictions_kind=depth")
    assert str(path) in str(error.value)


@pytest.mark.parametrize(
    ("shape", "message"),
    [((4, 2, 8, 8), r"shape \(4, 2, 8, 8\); expected \(N, H, W\) or \(N, 1, H, W\)"), ((4, 0, 8), "must be >= 1")],
)
def test_bad_shapes_are_refused(world_root, tmp_path, shape, message):
    path = tmp_path / "pred.npy"
    np.save(path, np.ones(shape, dtype=np.float32))
    with pytest.raises(DataError, match=message):
        _evaluate(world_root, tmp_path / "out", f"predictions={path}", "alignment=median")


def test_unreadable_files_and_unknown_values_are_refused(world_root, gts, tmp_path):
    several = tmp_path / "several.npz"
    np.savez(several, disp=np.ones((2, 4, 4)), other=np.ones(3))
    with pytest.raises(DataError, match=r"keys \['disp', 'other'\]"):
        _evaluate(world_root, tmp_path / "a", f"predictions={several}", "alignment=median")
    pickled = tmp_path / "pickled.npy"
    np.save(pickled, np.array([np.ones((4, 4))], dtype=object), allow_pickle=True)
    with pytest.raises(DataError, match="pickle-free"):
        _evaluate(world_root, tmp_path / "b", f"predictions={pickled}", "alignment=median")
    negative = tmp_path / "negative.npy"
    np.save(negative, -np.stack([_disparity(gt) for gt in gts]))
    with pytest.raises(DataError, match="map 0: .* negative disparities"):
        _evaluate(world_root, tmp_path / "c", f"predictions={negative}", "alignment=median")
    good = tmp_path / "good.npy"
    np.save(good, np.stack([_disparity(gt) for gt in gts]))
    with pytest.raises(ConfigError, match="predictions_kind=inverse: unknown"):
        _evaluate(world_root, tmp_path / "d", f"predictions={good}", "predictions_kind=inverse")
    with pytest.raises(ConfigError, match="alignment=mean: unknown"):
        _evaluate(world_root, tmp_path / "e", f"predictions={good}", "alignment=mean")
    with pytest.raises(ConfigError, match="contradicts alignment=lsq_scale"):
        _evaluate(world_root, tmp_path / "f", f"predictions={good}", "median_scaling=true", "alignment=lsq_scale")
