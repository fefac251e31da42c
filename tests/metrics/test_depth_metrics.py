"""Tests of superdepth.metrics.depth: per-image errors, crops, the disparity step, DepthMetrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from superdepth.metrics.depth import (
    DEPTH_ERROR_NAMES,
    DepthMetrics,
    compute_depth_errors,
    crop_mask,
    disparity_to_depth_at_gt_resolution,
    eigen_crop_mask,
    garg_crop_mask,
)


def _row_col_ranges(mask: torch.Tensor) -> tuple[tuple[int, int], tuple[int, int]]:
    rows = torch.nonzero(mask.any(dim=1))[:, 0]
    cols = torch.nonzero(mask.any(dim=0))[:, 0]
    return (int(rows[0]), int(rows[-1]) + 1), (int(cols[0]), int(cols[-1]) + 1)


# ---------------------------------------------------------------- compute_depth_errors


def test_hand_computed_errors():
    # gt = [1, 2, 4], pred = [2, 2, 2]: gt - pred = [-1, 0, 2], ratios max(gt/pred, pred/gt) = [2, 1, 2].
    errors = compute_depth_errors(np.array([1.0, 2.0, 4.0]), np.array([2.0, 2.0, 2.0]))
    assert set(errors) == set(DEPTH_ERROR_NAMES)
    assert all(isinstance(value, float) for value in errors.values())
    assert errors["abs_rel"] == pytest.approx((1 / 1 + 0 + 2 / 4) / 3)  # 0.5
    assert errors["sq_rel"] == pytest.approx((1 / 1 + 0 + 4 / 4) / 3)  # 2/3
    assert errors["rmse"] == pytest.approx(math.sqrt((1 + 0 + 4) / 3))
    assert errors["rmse_log"] == pytest.approx(math.log(2) * math.sqrt(2 / 3))
    assert errors["a1"] == pytest.approx(1 / 3)
    assert errors["a2"] == pytest.approx(1 / 3)
    assert errors["a3"] == pytest.approx(1 / 3)


def test_thresholds_separate_a1_a2_a3():
    # Ratios 1.2 < 1.25; 1.5 < 1.5625; 1.9 < 1.953125; 2.5 above all three.
    errors = compute_depth_errors(torch.ones(4), torch.tensor([1.2, 1.5, 1.9, 2.5]))
    assert (errors["a1"], errors["a2"], errors["a3"]) == pytest.approx((0.25, 0.5, 0.75))


def test_ten_percent_overestimate_is_analytic():
    gt = np.array([1.0, 5.0, 10.0, 30.0, 79.0])
    errors = compute_depth_errors(gt, gt * 1.1)
    assert errors["abs_rel"] == pytest.approx(0.1)
    assert errors["sq_rel"] == pytest.approx(0.01 * gt.mean())
    assert errors["rmse"] == pytest.approx(0.1 * math.sqrt((gt**2).mean()))
    assert errors["rmse_log"] == pytest.approx(math.log(1.1))
    assert (errors["a1"], errors["a2"], errors["a3"]) == (1.0, 1.0, 1.0)


def test_numpy_and_torch_inputs_agree():
    rng = np.random.default_rng(0)
    gt, pred = rng.uniform(1, 80, 50), rng.uniform(1, 80, 50)
    from_numpy = compute_depth_errors(gt, pred)
    from_torch = compute_depth_errors(torch.tensor(gt, dtype=torch.float32), torch.tensor(pred, dtype=torch.float32))
    for name in DEPTH_ERROR_NAMES:
        assert from_torch[name] == pytest.approx(from_numpy[name], rel=1e-5)


@pytest.mark.parametrize(
    "gt, pred, message",
    [
        (np.ones(3), np.ones(4), "same shape"),
        (np.ones((2, 2)), np.ones((2, 2)), "1-D"),
        (np.ones(0), np.ones(0), "empty"),
        (np.array([1.0, np.nan]), np.ones(2), "gt contains 1 non-finite"),
        (np.ones(2), np.array([1.0, np.inf]), "pred contains 1 non-finite"),
        (np.ones(2), np.array([1.0, 0.0]), "pred must be positive"),
        (np.array([-1.0, 1.0]), np.ones(2), "gt must be positive"),
    ],
)
def test_bad_inputs_raise(gt, pred, message):
    with pytest.raises(ValueError, match=message):
        compute_depth_errors(gt, pred)


def test_wrong_type_raises():
    with pytest.raises(TypeError, match="gt must be a numpy array or a torch tensor"):
        compute_depth_errors([1.0, 2.0], np.ones(2))


# ---------------------------------------------------------------- crops


def test_garg_and_eigen_crops_on_kitti_size():
    assert _row_col_ranges(garg_crop_mask(375, 1242)) == ((153, 371), (44, 1197))
    assert _row_col_ranges(eigen_crop_mask(375, 1242)) == ((124, 342), (44, 1197))
    mask = garg_crop_mask(375, 1242)
    assert mask.dtype == torch.bool and mask.shape == (375, 1242)
    assert int(mask.sum()) == (371 - 153) * (1197 - 44)  # a full rectangle


def test_crop_truncates_like_the_reference():
    # 0.99189189 * 370 = 366.9999993 and 0.03594771 * 1224 = 43.999997: truncation, not rounding.
    assert _row_col_ranges(garg_crop_mask(370, 1224)) == ((151, 366), (43, 1180))


def test_crop_mask_by_name():
    assert torch.equal(crop_mask("garg", 64, 128), garg_crop_mask(64, 128))
    assert torch.equal(crop_mask("eigen", 64, 128), eigen_crop_mask(64, 128))
    assert bool(crop_mask(None, 4, 5).all()) and crop_mask(None, 4, 5).shape == (4, 5)
    with pytest.raises(ValueError, match=r"unknown crop 'kitti'.*'garg', 'eigen', None"):
        crop_mask("kitti", 4, 5)


# ---------------------------------------------------------------- disparity -> depth


def test_disparity_to_depth_uses_gt_width_and_per_image_focal():
    disparity = torch.full((2, 1, 3, 6), 0.1)
    depth = disparity_to_depth_at_gt_resolution(disparity, (6, 12), torch.tensor([10.0, 20.0]), 0.5)
    assert depth.shape == (2, 1, 6, 12)
    # z = f * B / (d * W_gt) = 10 * 0.5 / (0.1 * 12) and 20 * 0.5 / (0.1 * 12).
    assert torch.allclose(depth[0], torch.full((1, 6, 12), 10 * 0.5 / 1.2))
    assert torch.allclose(depth[1], torch.full((1, 6, 12), 20 * 0.5 / 1.2))


def test_disparity_is_resized_before_conversion():
    disparity = torch.rand(1, 1, 4, 8) * 0.2 + 0.05
    depth = disparity_to_depth_at_gt_resolution(disparity, (8, 16), 720.0, 0.54)
    resized = F.interpolate(disparity, size=(8, 16), mode="bilinear", align_corners=False)
    assert torch.allclose(depth, 720.0 * 0.54 / (resized * 16))
    # Resizing depth instead would differ: 1 / mean != mean of 1 / x.
    depth_low = 720.0 * 0.54 / (disparity * 16)
    assert not torch.allclose(depth, F.interpolate(depth_low, size=(8, 16), mode="bilinear", align_corners=False))


def test_disparity_bad_inputs_raise():
    with pytest.raises(ValueError, match=r"\(B, 1, h, w\)"):
        disparity_to_depth_at_gt_resolution(torch.ones(1, 4, 8), (4, 8), 1.0, 1.0)
    with pytest.raises(ValueError, match="non-negative and finite"):
        disparity_to_depth_at_gt_resolution(torch.full((1, 1, 4, 8), -0.1), (4, 8), 1.0, 1.0)
    with pytest.raises(ValueError, match="non-negative and finite"):
        disparity_to_depth_at_gt_resolution(torch.full((1, 1, 4, 8), float("nan")), (4, 8), 1.0, 1.0)
    # Zero disparity (sky) is infinitely far: a large finite depth, which DepthMetrics caps at max_depth.
    far = disparity_to_depth_at_gt_resolution(torch.zeros(1, 1, 4, 8), (4, 8), 1.0, 1.0)
    assert torch.isfinite(far).all() and (far > 1e4).all()
    with pytest.raises(ValueError, match=r"focal_length_px must be a scalar or of shape \(2,\)"):
        disparity_to_depth_at_gt_resolution(torch.ones(2, 1, 4, 8), (4, 8), torch.ones(3), 1.0)


# ---------------------------------------------------------------- DepthMetrics


def _sparse_gt(height: int, width: int, seed: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    depth = torch.rand(height, width, generator=generator) * 90 + 0.5  # some beyond 80 m: masked out
    measured = torch.rand(height, width, generator=generator) < 0.3
    return depth * measured


def _reference_mean(preds, gts, crop, min_depth=1e-3, max_depth=80.0):
    """Mean over images of compute_depth_errors, with the protocol's masking spelled out with numpy."""
    totals = {name: [] for name in DEPTH_ERROR_NAMES}
    for pred, gt in zip(preds, gts):
        height, width = gt.shape
        pred = F.interpolate(pred[None, None].double(), size=(height, width), mode="bilinear", align_corners=False)
        pred, gt = pred[0, 0].numpy(), gt.double().numpy()
        valid = (gt > min_depth) & (gt < max_depth) & crop_mask(crop, height, width).numpy()
        errors = compute_depth_errors(gt[valid], np.clip(pred[valid], min_depth, max_depth))
        for name in DEPTH_ERROR_NAMES:
            totals[name].append(errors[name])
    return {name: float(np.mean(values)) for name, values in totals.items()}


@pytest.mark.parametrize("crop", ["garg", "eigen", None])
def test_metric_is_mean_of_per_image_errors_for_mixed_sizes(crop):
    sizes = [(40, 120), (37, 118), (41, 121), (38, 119)]
    gts = [_sparse_gt(h, w, seed) for seed, (h, w) in enumerate(sizes)]
    preds = torch.rand(len(sizes), 1, 16, 48, generator=torch.Generator().manual_seed(9)) * 100 + 0.1
    metric = DepthMetrics(crop=crop)
    metric.update(preds[:2], gts[:2])
    metric.update(preds[2:], gts[2:])
    result = metric.compute()
    expected = _reference_mean(list(preds[:, 0]), gts, crop)
    for name in DEPTH_ERROR_NAMES:
        assert float(result[name]) == pytest.approx(expected[name], rel=1e-9)
    assert int(result["num_images"]) == 4 and int(result["num_skipped"]) == 0
    assert "ratio_median" not in result


def test_per_image_errors_are_each_images_errors_in_order_with_nan_for_a_skipped_image():
    sizes = [(40, 120), (37, 118), (41, 121)]
    gts = [_sparse_gt(h, w, seed) for seed, (h, w) in enumerate(sizes)]
    gts.insert(1, torch.zeros(39, 119))  # no measurement: skipped, a NaN row in its place
    preds = torch.rand(4, 1, 16, 48, generator=torch.Generator().manual_seed(3)) * 100 + 0.1
    metric = DepthMetrics(crop="garg", per_image=True)
    metric.update(preds[:2], gts[:2])
    metric.update(preds[2:], gts[2:])
    rows = metric.per_image_errors()
    assert rows.shape == (4, len(DEPTH_ERROR_NAMES)) and rows.dtype == torch.float64
    assert torch.isnan(rows[1]).all() and not torch.isnan(rows[[0, 2, 3]]).any()
    for row, image in zip((0, 2, 3), (0, 2, 3)):
        expected = _reference_mean([preds[image, 0]], [gts[image]], "garg")
        assert rows[row].tolist() == pytest.approx([expected[n] for n in DEPTH_ERROR_NAMES], rel=1e-6)
    means = metric.compute()
    assert rows.nanmean(dim=0).tolist() == pytest.approx([float(means[n]) for n in DEPTH_ERROR_NAMES], rel=1e-6)
    with pytest.raises(RuntimeError, match="keeps no per-image errors"):
        DepthMetrics().per_image_errors()


def test_pixels_outside_the_crop_are_ignored():
    gt = torch.full((1, 1, 64, 128), 10.0)
    pred = gt.clone()
    pred[..., :20, :] = 70.0  # rows above the Garg crop (0.408 * 64 = 26)
    assert float(DepthMetrics(crop="garg").forward(pred, gt)["abs_rel"]) == 0.0
    uncropped = DepthMetrics(crop=None)
    uncropped.update(pred, gt)
    assert float(uncropped.compute()["abs_rel"]) == pytest.approx(20 / 64 * 6.0)


def test_prediction_is_clamped_to_depth_range():
    gt = torch.full((1, 1, 8, 8), 40.0)
    metric = DepthMetrics(crop=None)
    metric.update(torch.full((1, 8, 8), 200.0), gt)  # (B, h, w) prediction, clamped to 80
    assert float(metric.compute()["abs_rel"]) == pytest.approx(1.0)


def test_depth_cap_masks_far_ground_truth():
    gt = torch.tensor([[[[10.0, 60.0]]]])
    pred = torch.tensor([[[[10.0, 30.0]]]])
    capped = DepthMetrics(max_depth=50.0, crop=None)
    capped.update(pred, gt)
    assert float(capped.compute()["abs_rel"]) == 0.0


def test_ten_percent_overestimate_through_the_metric():
    gt = torch.rand(2, 1, 32, 64, generator=torch.Generator().manual_seed(1)) * 60 + 1
    metric = DepthMetrics(crop=None)
    metric.update(gt * 1.1, gt)
    result = metric.compute()
    assert float(result["abs_rel"]) == pytest.approx(0.1)
    assert float(result["rmse_log"]) == pytest.approx(math.log(1.1))
    assert float(result["a1"]) == 1.0


def test_median_scaling_recovers_scaled_prediction():
    gts = [torch.rand(30, 60, generator=torch.Generator().manual_seed(seed)) * 70 + 1 for seed in range(2)]
    preds = [gts[0] * 2.0, gts[1] * 4.0]  # ratios median(gt) / median(pred) = 0.5 and 0.25
    metric = DepthMetrics(crop="garg", median_scaling=True)
    metric.update(preds, gts)
    result = metric.compute()
    assert float(result["abs_rel"]) == pytest.approx(0.0, abs=1e-12)
    assert float(result["rmse"]) == pytest.approx(0.0, abs=1e-10)
    assert float(result["a1"]) == 1.0
    assert float(result["ratio_median"]) == pytest.approx(0.375)  # mean of the two middle values
    assert float(result["ratio_std"]) == pytest.approx(0.125)  # population std of [0.5, 0.25]


def test_median_uses_mean_of_middle_values_like_numpy():
    gt = torch.tensor([[1.0, 2.0, 3.0, 10.0]])
    pred = torch.full((1, 4), 2.0)
    metric = DepthMetrics(crop=None, median_scaling=True)
    metric.update([pred], [gt])
    assert float(metric.compute()["ratio_median"]) == pytest.approx(np.median([1, 2, 3, 10]) / 2.0)


def test_empty_mask_image_is_skipped_and_counted():
    gt = torch.rand(3, 1, 16, 32, generator=torch.Generator().manual_seed(2)) * 50 + 1
    gt[1] = 0.0  # no measurement at all
    pred = gt * 1.2
    pred[1] = 5.0
    metric = DepthMetrics(crop=None, median_scaling=True)
    metric.update(pred, gt)
    result = metric.compute()
    assert int(result["num_images"]) == 2 and int(result["num_skipped"]) == 1
    assert all(math.isfinite(float(result[name])) for name in DEPTH_ERROR_NAMES)
    assert float(result["ratio_median"]) == pytest.approx(1 / 1.2)


def test_all_images_skipped_raises_on_compute():
    metric = DepthMetrics(crop=None)
    metric.update(torch.ones(1, 1, 4, 4), torch.zeros(1, 1, 4, 4))
    with pytest.raises(RuntimeError, match="1 skipped"):
        metric.compute()


def test_non_finite_prediction_names_the_image():
    gt = torch.ones(3, 1, 4, 4) * 10
    pred = gt.clone()
    pred[2, 0, 1, 1] = float("nan")
    with pytest.raises(ValueError, match="image 2"):
        DepthMetrics(crop=None).update(pred, gt)


def test_mismatched_batch_and_shapes_raise():
    with pytest.raises(ValueError, match="2 images but gt_depth has 3"):
        DepthMetrics().update(torch.ones(2, 1, 4, 4), torch.ones(3, 1, 4, 4))
    with pytest.raises(ValueError, match=r"gt_depth must have shape \(B, 1, H, W\)"):
        DepthMetrics().update(torch.ones(2, 1, 4, 4), torch.ones(2, 2, 4, 4))
    with pytest.raises(ValueError, match="unknown crop"):
        DepthMetrics(crop="center")


@pytest.mark.parametrize("median_scaling", [False, True])
def test_states_merge_like_one_metric_over_all_data(median_scaling):
    gts = [_sparse_gt(24, 64, seed) for seed in range(6)]
    gts[3] = torch.zeros(24, 64)
    preds = [torch.rand(12, 32, generator=torch.Generator().manual_seed(10 + i)) * 60 + 1 for i in range(6)]
    whole, first_half, second_half = (DepthMetrics(median_scaling=median_scaling) for _ in range(3))
    whole.update(preds, gts)
    first_half.update(preds[:3], gts[:3])
    second_half.update(preds[3:], gts[3:])
    first_half.merge_state(second_half)
    merged, expected = first_half.compute(), whole.compute()
    assert set(merged) == set(expected)
    for name in expected:
        assert torch.allclose(merged[name], expected[name], rtol=1e-12, atol=0)
    assert int(merged["num_skipped"]) == 1 and int(merged["num_images"]) == 5


def _distributed_worker(rank: int, world_size: int, init_file: str, result_file: str) -> None:
    import torch.distributed as dist

    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world_size)
    try:
        gts, preds = _distributed_data()
        metric = DepthMetrics(median_scaling=True)
        # Rank 1 only sees an image without measurements: it holds no scale ratio, the corner case of syncing.
        indices = [0, 1, 2] if rank == 0 else [3]
        metric.update([preds[i] for i in indices], [gts[i] for i in indices])
        result = metric.compute()  # torchmetrics gathers the states from both ranks here
        if rank == 0:
            torch.save({name: value.clone() for name, value in result.items()}, result_file)
    finally:
        dist.destroy_process_group()


def _distributed_data() -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    gts = [_sparse_gt(24, 64, seed) for seed in range(4)]
    gts[3] = torch.zeros(24, 64)
    preds = [torch.rand(12, 32, generator=torch.Generator().manual_seed(20 + i)) * 60 + 1 for i in range(4)]
    return gts, preds


@pytest.mark.slow  # spawns two processes: about 6 s on a shared 2-core machine
def test_states_sync_across_two_processes(tmp_path):
    import torch.multiprocessing as mp

    result_file = tmp_path / "result.pt"
    mp.spawn(_distributed_worker, args=(2, str(tmp_path / "init"), str(result_file)), nprocs=2, join=True)
    synced = torch.load(result_file, weights_only=True)
    gts, preds = _distributed_data()
    single = DepthMetrics(median_scaling=True)
    single.update(preds, gts)
    expected = single.compute()
    assert set(synced) == set(expected)
    for name in expected:
        assert torch.allclose(synced[name], expected[name], rtol=1e-12, atol=0), name
    assert int(synced["num_images"]) == 3 and int(synced["num_skipped"]) == 1


def test_compute_returns_float64_scalars():
    metric = DepthMetrics(crop=None, median_scaling=True)
    metric.update(torch.full((1, 1, 4, 4), 3.0), torch.full((1, 1, 4, 4), 2.0))
    result = metric.compute()
    assert set(result) == set(DEPTH_ERROR_NAMES) | {"num_images", "num_skipped", "ratio_median", "ratio_std"}
    assert all(value.dtype == torch.float64 and value.ndim == 0 for value in result.values())
