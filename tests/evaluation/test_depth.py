"""Depth evaluation through the whole CLI: known predictions give the analytic metrics; checkpoints as data."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from superdepth.config import CONF_DIR
from superdepth.metrics.depth import garg_crop_mask
from superdepth.report import METRIC_KEYS

from helpers.runs import tiny_world_overrides, write_tampered_checkpoint

WORLD = tiny_world_overrides(None)  # the world root is given per test


@pytest.fixture(scope="module")
def world_root(tiny_world) -> Path:
    return tiny_world


def _test_ground_truths(world_root: Path, split: str = "test") -> list[np.ndarray]:
    import hydra

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=["resolution=128x64", f"data.world_root={world_root}", *WORLD])
    datamodule = hydra.utils.instantiate(cfg.data)
    datamodule.setup({"test": "test", "val": "validate"}[split])
    dataset = datamodule.datasets[split]
    return [dataset[i]["gt_depth"][0].numpy() for i in range(len(dataset))]


def _test_samples(world_root: Path) -> list[tuple[str, int, int]]:
    import hydra

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=["resolution=128x64", f"data.world_root={world_root}", *WORLD])
    datamodule = hydra.utils.instantiate(cfg.data)
    datamodule.setup("test")
    dataset = datamodule.datasets["test"]
    return [(s["drive"], int(s["frame"]), int(s["camera"])) for s in (dataset[i] for i in range(len(dataset)))]


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "superdepth.evaluate", *args],
        capture_output=True,
        text=True,
        env=dict(os.environ),
        timeout=300,
    )


def test_known_prediction_gives_the_analytic_metrics_through_the_cli(world_root, tmp_path):
    gts = _test_ground_truths(world_root)
    # 0.9 x GT: never above the 80 m cap, so no clamping; abs_rel 0.1, a1 1, rmse_log |log 0.9| exactly.
    predictions = tmp_path / "pred.npz"
    np.savez_compressed(predictions, **{f"depth_{i:05d}": 0.9 * gt for i, gt in enumerate(gts)})
    result = _cli(
        f"predictions={predictions}",
        "data=synthetic",
        f"data.world_root={world_root}",
        *WORLD,
        f"output_dir={tmp_path / 'out'}",
        "progress_bar=false",
        "name=gt_x0.9",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    written = json.loads((tmp_path / "out" / "depth_metrics.json").read_text())
    metrics = written["metrics"]
    sq_rel, rmse = [], []
    for gt in gts:
        valid = gt[(gt > 1e-3) & (gt < 80) & garg_crop_mask(*gt.shape).numpy()].astype(np.float64)
        sq_rel.append(np.mean((0.1 * valid) ** 2 / valid))
        rmse.append(np.sqrt(np.mean((0.1 * valid) ** 2)))
    assert metrics["num_images"] == len(gts)
    assert metrics["abs_rel"] == pytest.approx(0.1, rel=1e-5)
    assert metrics["sq_rel"] == pytest.approx(np.mean(sq_rel), rel=1e-5)
    assert metrics["rmse"] == pytest.approx(np.mean(rmse), rel=1e-5)
    assert metrics["rmse_log"] == pytest.approx(-math.log(0.9), rel=1e-5)
    assert metrics["a1"] == metrics["a2"] == metrics["a3"] == 1.0
    assert written["protocol"] == {
        "crop": "garg",
        "min_depth": 1e-3,
        "max_depth": 80.0,
        "median_scaling": False,
        "alignment": "none",
        "post_process": False,
        "split": "test",
    }
    row = (tmp_path / "out" / "depth_metrics.md").read_text().splitlines()[-1]
    assert row.startswith("| gt_x0.9 | 0.100 |")
    # The command's log, held until the output folder was created, then copied into it.
    assert "][INFO] - " in (tmp_path / "out" / "evaluate.log").read_text()
    # per_image is off by default: no per-image file, no key naming one.
    assert "per_image" not in written and not (tmp_path / "out" / "depth_per_image.csv").exists()


def test_per_image_rows_give_each_images_known_errors_in_split_order(world_root, tmp_path):
    gts = _test_ground_truths(world_root)
    scales = [1.0 - 0.03 * (i + 1) for i in range(len(gts))]  # below 1: no clamping at the 80 m cap
    predictions = tmp_path / "pred.npz"
    np.savez_compressed(predictions, **{f"depth_{i:05d}": s * gt for i, (s, gt) in enumerate(zip(scales, gts))})
    out = tmp_path / "out"
    args = [f"predictions={predictions}", "data=synthetic", f"data.world_root={world_root}", *WORLD]
    result = _cli(*args, f"output_dir={out}", "progress_bar=false", "per_image=true")
    assert result.returncode == 0, result.stderr[-3000:]
    written = json.loads((out / "depth_metrics.json").read_text())
    assert written["per_image"] == "depth_per_image.csv"
    with (out / "depth_per_image.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == ["index", "drive", "frame", "camera", *METRIC_KEYS]
    assert [int(r["index"]) for r in rows] == list(range(len(gts)))
    assert [float(r["abs_rel"]) for r in rows] == pytest.approx([1 - s for s in scales], abs=2e-6)
    assert [float(r["rmse_log"]) for r in rows] == pytest.approx([-math.log(s) for s in scales], abs=2e-6)
    assert [float(r["a1"]) for r in rows] == [1.0 if 1 / s < 1.25 else 0.0 for s in scales]
    # The names are the split's samples, and the columns average to the metrics.
    samples = _test_samples(world_root)
    assert [(r["drive"], int(r["frame"]), int(r["camera"])) for r in rows] == samples
    for key, value in written["metrics"].items():
        if key in rows[0]:
            assert np.mean([float(r[key]) for r in rows]) == pytest.approx(value, abs=1e-5), key


def test_split_val_scores_the_validation_split_and_says_so(world_root, tmp_path):
    test_gts, val_gts = _test_ground_truths(world_root), _test_ground_truths(world_root, "val")
    assert len(val_gts) != len(test_gts) or any(not np.array_equal(a, b) for a, b in zip(val_gts, test_gts))
    # Exact on the val split, 0.8 x GT per image: a prediction meant for the test split would not score this.
    predictions = tmp_path / "pred.npz"
    np.savez_compressed(predictions, **{f"depth_{i:05d}": 0.8 * gt for i, gt in enumerate(val_gts)})
    args = [f"predictions={predictions}", "data=synthetic", f"data.world_root={world_root}", *WORLD]
    result = _cli(*args, f"output_dir={tmp_path / 'out'}", "progress_bar=false", "split=val", "per_image=true")
    assert result.returncode == 0, result.stderr[-3000:]
    written = json.loads((tmp_path / "out" / "depth_metrics.json").read_text())
    assert written["protocol"]["split"] == "val"
    assert written["metrics"]["num_images"] == len(val_gts)
    assert written["metrics"]["abs_rel"] == pytest.approx(0.2, rel=1e-5)
    with (tmp_path / "out" / "depth_per_image.csv").open() as handle:
        assert len(list(csv.DictReader(handle))) == len(val_gts)
    bad = _cli(*args, f"output_dir={tmp_path / 'bad'}", "progress_bar=false", "split=train")
    assert bad.returncode != 0 and "split=train: must be one of test, val" in bad.stderr


def test_median_scaling_recovers_a_scaled_prediction(world_root, tmp_path):
    gts = _test_ground_truths(world_root)
    predictions = tmp_path / "pred.npz"
    np.savez_compressed(predictions, **{f"depth_{i:05d}": 0.25 * gt for i, gt in enumerate(gts)})
    result = _cli(
        f"predictions={predictions}",
        "data=synthetic",
        f"data.world_root={world_root}",
        *WORLD,
        f"output_dir={tmp_path / 'out'}",
        "progress_bar=false",
        "median_scaling=true",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = json.loads((tmp_path / "out" / "depth_metrics.json").read_text())["metrics"]
    assert metrics["abs_rel"] == pytest.approx(0.0, abs=1e-6)
    assert metrics["ratio_median"] == pytest.approx(4.0, rel=1e-5)


def test_eval_refuses_a_tampered_checkpoint_without_running_it(tmp_path):
    evil = tmp_path / "evil.ckpt"
    marker = write_tampered_checkpoint(evil)
    result = _cli(f"checkpoint={evil}", f"output_dir={tmp_path / 'out'}", "progress_bar=false")
    assert result.returncode != 0 and "refused" in result.stderr
    assert not marker.exists()


def test_needs_exactly_one_source(tmp_path):
    result = _cli(f"output_dir={tmp_path}", "progress_bar=false")
    assert result.returncode != 0 and "exactly one of checkpoint" in result.stderr


def test_the_stereo_baseline_is_each_drives_calibrated_one_unless_the_protocol_names_one(one_step_checkpoint, tmp_path):
    # Godard et al.'s and monodepth2's evaluation code take KITTI's nominal 0.54 m; the calibration gives 0.5327 m
    # on 2011_09_26: stereo_baseline_m=0.54 reproduces their depth scale. Depth is f B / d: linear in B, so the
    # per-image median ratio gt / pred halves when B doubles.
    from superdepth.errors import ConfigError
    from superdepth.evaluation.depth import evaluate_depth

    def evaluate(name: str, *extra: str) -> dict:
        overrides = [f"checkpoint={one_step_checkpoint}", f"output_dir={tmp_path / name}", "progress_bar=false"]
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose("eval", overrides=[*overrides, "num_workers=0", "device=cpu", "alignment=median", *extra])
        return evaluate_depth(cfg)

    calibrated = evaluate("calibrated")
    (baseline,) = calibrated["protocol"]["stereo_baselines_used_m"]
    assert calibrated["protocol"]["stereo_baseline_m"] is None and 0.4 < baseline < 0.7
    doubled = evaluate("doubled", f"stereo_baseline_m={2 * baseline}")
    assert doubled["protocol"]["stereo_baselines_used_m"] == [pytest.approx(2 * baseline)]
    assert doubled["protocol"]["stereo_baseline_m"] == pytest.approx(2 * baseline)
    ratio, doubled_ratio = calibrated["metrics"]["ratio_median"], doubled["metrics"]["ratio_median"]
    assert doubled_ratio == pytest.approx(ratio / 2, rel=1e-5)
    assert doubled["metrics"]["abs_rel"] == pytest.approx(calibrated["metrics"]["abs_rel"], abs=1e-5)  # median-aligned
    # The model has no flip-augmentation layer and no post_process was asked for: no flip blend at all.
    assert calibrated["protocol"]["flip_blend"] == "none"
    for bad in ("0", "-0.54", "nan", "'0.54 m'"):
        with pytest.raises(ConfigError, match=r"stereo_baseline_m=.*: a positive number of metres"):
            evaluate("bad", f"stereo_baseline_m={bad}")


def test_the_stereo_baseline_applies_to_a_checkpoint_only(world_root, tmp_path):
    predictions = tmp_path / "pred.npz"
    np.savez_compressed(predictions, depth_00000=np.ones((48, 160), np.float32))
    args = [f"predictions={predictions}", "data=synthetic", f"data.world_root={world_root}", *WORLD]
    result = _cli(*args, f"output_dir={tmp_path / 'out'}", "progress_bar=false", "stereo_baseline_m=0.54")
    assert result.returncode != 0 and "stereo_baseline_m=0.54: applies to checkpoint= only" in result.stderr
