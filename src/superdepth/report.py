"""What a finished run prints and records: the metrics table, a constant-depth baseline, where things are."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from rich.console import Console
from rich.table import Table

__all__ = ["METRIC_KEYS", "constant_depth_baseline", "metrics_table_markdown", "print_run_summary"]

METRIC_KEYS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")


def _test_ground_truths(datamodule: Any) -> list[torch.Tensor]:
    """Every ground-truth map of the test split, (H, W) each, read from the dataset (not the sharded loader)."""
    if "test" not in datamodule.datasets:
        datamodule.setup("test")
    dataset = datamodule.datasets["test"]
    return [dataset[i]["gt_depth"].reshape(dataset[i]["gt_depth"].shape[-2:]).float() for i in range(len(dataset))]


def constant_depth_baseline(datamodule: Any, metrics_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """Eigen metrics of the best constant-depth predictor on the test split, for comparison.

    The constant is the median of all valid ground-truth depths of the split (under the same crop and
    caps), which favours the baseline: it is told the split's depth statistics. Runs in one process over
    the whole split (no metric sync), so call it on rank 0 only. ``protocol``: the crop and depth range it was
    scored under.
    """
    # superdepth.metrics pulls in torchmetrics (~1.4 s): kept off the start-up of superdepth-eval
    from superdepth.metrics.depth import DepthMetrics, crop_mask

    min_depth = float(metrics_cfg.get("min_depth", 1e-3))
    max_depth = float(metrics_cfg.get("max_depth", 80.0))
    crop = metrics_cfg.get("crop", "garg")
    gts = _test_ground_truths(datamodule)
    valid_values = []
    for gt in gts:
        mask = (gt > min_depth) & (gt < max_depth)
        if crop is not None:
            mask &= crop_mask(crop, *gt.shape)
        valid_values.append(gt[mask])
    constant = float(torch.cat(valid_values).median())
    metric = DepthMetrics(**dict(metrics_cfg), sync_on_compute=False)
    for gt in gts:
        metric.update(torch.full((1, 1, *gt.shape), constant), gt.reshape(1, 1, *gt.shape))
    values: dict[str, Any] = {k: float(v) for k, v in metric.compute().items()}
    values["constant_depth_m"] = constant
    # Under which protocol: a table scored under another (eval.max_depth=50) must not quote these as its own.
    values["protocol"] = {"crop": crop, "min_depth": min_depth, "max_depth": max_depth}
    return values


def metrics_table_markdown(rows: Mapping[str, Mapping[str, float]]) -> str:
    """A markdown table with one row per entry of ``rows`` and the Eigen metric columns."""
    header = "| | " + " | ".join(METRIC_KEYS) + " |"
    lines = [header, "|---|" + "---|" * len(METRIC_KEYS)]
    for name, values in rows.items():
        cells = [f"{values[k]:.3f}" if k in values else "-" for k in METRIC_KEYS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def print_run_summary(result: Mapping[str, Any], run_dir: Path) -> None:
    """One screen at the end of a run: metrics, where things were written, how to look at them."""
    console = Console()
    if not result.get("test"):
        console.print(
            "no depth test: the data has no depth ground truth (odometry layout); score the pose net "
            f"with superdepth-eval task=odometry checkpoint={result.get('checkpoint')}"
        )
        table = None
    else:
        table = Table(title="Test metrics (Eigen protocol)")
    if table is not None:
        table.add_column("")
        for key in METRIC_KEYS:
            table.add_column(key, justify="right")
        rows = {"model": result["test"]}
        if result.get("constant_depth_baseline"):
            rows["constant"] = result["constant_depth_baseline"]  # the best constant depth (metrics.json)
        for name, values in rows.items():
            table.add_row(name, *[f"{values[k]:.4f}" if k in values else "-" for k in METRIC_KEYS])
        console.print(table)
    console.print(f"run dir      {run_dir}")
    console.print(f"checkpoint   {result.get('checkpoint')}")
    console.print(f"metrics      {run_dir / 'metrics.json'}")
    if (run_dir / "tensorboard").is_dir():  # logger=csv (or none) writes no TensorBoard folder
        console.print(f"tensorboard  tensorboard --logdir {run_dir / 'tensorboard'}")
    console.print(f"steps {result.get('global_step')}, wall time {result.get('wall_time_s')} s")
