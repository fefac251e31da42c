"""Depth evaluation on the Eigen protocol: ``superdepth-eval checkpoint=PATH`` (``python -m superdepth.evaluate``).

Configuration ``conf/eval.yaml``. The split and its ground truth come from the checkpoint's own data config
(the synthetic test split for a model trained on the world), or from a ``data=`` group choice with its keys
(``data=kitti_eigen data.root=... data.gt=gt_depths.npz``); images are fed at the checkpoint's training
resolution. Protocol (Eigen et al., NIPS 2014; Garg crop): disparity resized to the GT size, then depth = f B / (d W);
``crop`` garg (default), eigen or null; ``max_depth`` 80 or 50; metric scale (stereo) or an ``alignment``;
``post_process`` adds Godard's flip post-processing at test time.

``predictions=PATH`` scores precomputed maps instead of a checkpoint, e.g. another method's output, in split
order and at any resolution: a ``.npz`` with one map per key ``depth_00000`` ..., or one stacked ``(N, H, W)`` /
``(N, 1, H, W)`` array, in a ``.npy`` (monodepth2's ``evaluate_depth.py --save_pred_disps`` file, the one its
``--ext_disp_to_eval`` reads) or a single-array ``.npz``. ``predictions_kind``: ``depth`` (metres, resized
bilinearly to the GT by the metric) or ``disparity`` (inverse depth up to a scale: resized bilinearly to the GT
size, clamped at 1e-12, then depth = 1 / disparity, as monodepth2 does); ``null`` reads ``depth_00000`` ... keys as
depth and a stacked array as disparity, and logs which. ``pred_depth_scale`` multiplies the depth (monodepth2's
``--pred_depth_scale_factor``, 5.4 for its stereo models). A disparity carries no metric scale of its own, so
``predictions_kind=disparity`` needs ``pred_depth_scale`` or an ``alignment``.

``alignment`` (per image, on the valid pixels, :class:`superdepth.metrics.depth.DepthMetrics`): ``none``,
``median`` (``median_scaling=true`` is its alias), ``lsq_scale`` or ``lsq_scale_shift`` (least squares in inverse
depth, Ranftl et al., MiDaS, TPAMI 2020); recorded in the protocol.

Runs on ``device`` (default: cuda when available). Writes ``<output_dir>/depth_metrics.json`` (metrics, protocol,
counts; for ``predictions=`` how the file was read) and ``depth_metrics.md`` (a table row).
Checkpoints are read as data only (``weights_only=True``).

``task=odometry`` (:func:`superdepth.evaluation.odometry.evaluate_odometry`) scores a pose-stage checkpoint, or
``predictions=FOLDER`` of KITTI ``XX.txt`` poses files, on odometry sequences (``data=kitti_odometry`` or
``data=synthetic_odometry``): per-sequence t_rel / r_rel (KITTI odometry devkit, Geiger et al., CVPR 2012) and ATE with
train / test / overall averages (the paper's Table 2), into ``odometry_metrics.json``, ``odometry_table.md``,
``trajectories/XX.txt`` and ``plots/XX.png``.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig
from rich.progress import track

from superdepth.config import evaluation_data_config
from superdepth.errors import ConfigError, DataError
from superdepth.evaluation.common import model_or_predictions
from superdepth.evaluation.prediction_files import PredictionsFile, check_prediction_count, prediction_depth
from superdepth.output_folder import create_output_dir
from superdepth.report import METRIC_KEYS

__all__ = ["ALIGNMENTS", "PREDICTIONS_KINDS", "evaluate_depth"]

log = logging.getLogger(__name__)

PREDICTIONS_KINDS: tuple[str, ...] = ("depth", "disparity")
# The same names as superdepth.metrics.depth.ALIGNMENT_NAMES, which pulls in torchmetrics (~1.4 s).
ALIGNMENTS: tuple[str, ...] = ("none", "median", "lsq_scale", "lsq_scale_shift")


def _alignment(cfg: DictConfig) -> str:
    """``cfg.alignment`` with ``median_scaling=true`` as the alias of ``median`` (null: ``none``)."""
    alignment = cfg.get("alignment")
    alignment = "none" if alignment is None else str(alignment)
    if alignment not in ALIGNMENTS:
        raise ConfigError(f"alignment={alignment}: unknown; choose one of {', '.join(ALIGNMENTS)}")
    if bool(cfg.get("median_scaling", False)):
        if alignment not in ("none", "median"):
            raise ConfigError(f"median_scaling=true is alignment=median; it contradicts alignment={alignment}")
        return "median"
    return alignment


def _prediction_reading(cfg: DictConfig, predictions: PredictionsFile, alignment: str) -> tuple[str, float]:
    """``(kind, scale)`` of the predictions: what the maps hold, and the factor applied to their depth."""
    kind = cfg.get("predictions_kind")
    if kind is None:
        kind = "disparity" if predictions.stacked else "depth"
        why = "a stacked array, as monodepth2 writes" if predictions.stacked else "depth_00000 ... keys"
        log.info(
            "%s: %s, read as %s (predictions_kind=null); set predictions_kind=depth|disparity otherwise",
            predictions.label,
            why,
            kind,
        )
    elif kind not in PREDICTIONS_KINDS:
        raise ConfigError(f"predictions_kind={kind}: unknown; choose one of {', '.join(PREDICTIONS_KINDS)}")
    scale = cfg.get("pred_depth_scale")
    if scale is None:
        if kind == "disparity" and alignment == "none":
            raise ConfigError(
                f"{predictions.label} holds disparities (predictions_kind=disparity), which have no metric scale: "
                "give alignment=median (monodepth2's monocular protocol), lsq_scale or lsq_scale_shift, or "
                "pred_depth_scale=S for depth = S / disparity (5.4 for monodepth2's stereo models)"
            )
        scale = 1.0
    scale = float(scale)
    if not (np.isfinite(scale) and scale > 0):
        raise ConfigError(f"pred_depth_scale={scale:g}: must be positive and finite")
    return str(kind), scale


def _crop(crop: str | None, datamodule: Any) -> str | None:
    """``crop=auto``: the Garg crop for KITTI's layouts (the paper's protocol), none for another camera's images."""
    if crop != "auto":
        return crop
    return None if getattr(datamodule, "layout", None) == "stereo_folder" else "garg"


PER_IMAGE_FILE = "depth_per_image.csv"
# split= and the Lightning stage that builds it
_SPLIT_STAGES = {"test": "test", "val": "validate"}
_IMAGE_KEYS = ("index", "drive", "frame", "camera")


def _image_names(batch: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Which test image each sample of ``batch`` is: its split index, drive (or sequence), frame and camera,
    where the batch holds them (``None`` otherwise)."""
    size = len(batch["index"])
    names = []
    for i in range(size):
        name = {}
        for key in _IMAGE_KEYS:
            values = batch.get(key)
            value = None if values is None else values[i]
            name[key] = value.item() if torch.is_tensor(value) else value
        names.append(name)
    return names


def write_per_image_csv(path: Path, images: Sequence[Mapping[str, Any]], errors: torch.Tensor) -> None:
    """``path``: one row per scored image, ``index, drive, frame, camera`` then the seven errors of
    ``METRIC_KEYS`` (``errors``: ``(N, 7)``, ``DEPTH_ERROR_NAMES`` order, NaN for an image with no valid
    pixel, written as an empty cell)."""
    from superdepth.metrics.depth import DEPTH_ERROR_NAMES  # see evaluate_depth: torchmetrics off the start-up

    if len(images) != errors.shape[0]:
        raise RuntimeError(f"{len(images)} images were scored but the metric holds {errors.shape[0]} rows")
    columns = [DEPTH_ERROR_NAMES.index(key) for key in METRIC_KEYS]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([*_IMAGE_KEYS, *METRIC_KEYS])
        for image, row in zip(images, errors.tolist()):
            values = [row[c] for c in columns]
            cells = ["" if math.isnan(v) else f"{v:.6f}" for v in values]
            writer.writerow([("" if image[k] is None else image[k]) for k in _IMAGE_KEYS] + cells)


def _stereo_baseline(cfg: DictConfig) -> float | None:
    """``stereo_baseline_m``: None (each drive's calibrated baseline) or a positive number of metres."""
    value = cfg.get("stereo_baseline_m")
    if value is None:
        return None
    if cfg.checkpoint is None:
        raise ConfigError(f"stereo_baseline_m={value}: applies to checkpoint= only (predictions= are depths already)")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(
            f"stereo_baseline_m={value!r}: a positive number of metres (0.54: KITTI's nominal rig distance), "
            "or null for each drive's calibrated baseline"
        )
    return float(value)


def _flip_blend(module: Any, post_process: bool) -> str:
    """Which flip blend the scored disparities carry: ``model`` (the flip-augmentation layer blends in every
    forward pass, so ``post_process`` adds nothing), ``post_process`` (Godard's, at test time) or ``none``."""
    if module.depth_net.enabled:
        return "model"
    return "post_process" if post_process else "none"


def evaluate_depth(cfg: DictConfig) -> dict[str, Any]:
    """Score a checkpoint (or a predictions file) on the test split (``split=val``: the validation split, the one
    training selects its checkpoints by); returns what ``depth_metrics.json`` holds."""
    # superdepth.metrics pulls in torchmetrics (~1.4 s): kept off the start-up of superdepth-eval
    from superdepth.metrics.depth import DepthMetrics

    alignment = _alignment(cfg)
    split = cfg.get("split", "test")
    if split not in _SPLIT_STAGES:
        raise ConfigError(f"split={split}: must be one of {', '.join(_SPLIT_STAGES)}")
    if cfg.checkpoint is not None:
        for key in ("predictions_kind", "pred_depth_scale"):
            if cfg.get(key) is not None:
                raise ConfigError(f"{key}={cfg.get(key)}: applies to predictions= only, not to a checkpoint")
    stereo_baseline = _stereo_baseline(cfg)
    module, run_cfg, device = model_or_predictions(cfg, "predictions=PATH (.npz or .npy)")
    with contextlib.ExitStack() as stack:
        predictions, reading = None, None
        if module is None:
            predictions_path = Path(cfg.predictions)
            if not predictions_path.is_file():
                raise ConfigError(f"predictions={predictions_path}: no such file")
            # Opened (and its kind resolved) before the data is set up, so that a wrong file fails at once.
            predictions = stack.enter_context(PredictionsFile(predictions_path))
            kind, scale = _prediction_reading(cfg, predictions, alignment)
            reading = {"kind": kind, "pred_depth_scale": scale, "stacked": predictions.stacked}
        datamodule = hydra.utils.instantiate(evaluation_data_config(cfg, run_cfg))
        datamodule.prepare_data()
        datamodule.setup(_SPLIT_STAGES[split])
        if split not in getattr(datamodule, "datasets", {split: None}):
            raise ConfigError(f"split={split}: the data config has no {split} split")
        crop = _crop(cfg.crop, datamodule)
        per_image = bool(cfg.get("per_image", False))
        metric = DepthMetrics(
            min_depth=float(cfg.min_depth),
            max_depth=float(cfg.max_depth),
            crop=crop,
            alignment=alignment,
            per_image=per_image,
            sync_on_compute=False,
        )
        loader = datamodule.val_dataloader() if split == "val" else datamodule.test_dataloader()
        images: list[dict[str, Any]] = []  # which image each per-image row is, in the order scored
        baselines: set[float] = set()  # the stereo baselines depth was computed with (metres)
        if module is not None:
            module.eval_post_process = bool(cfg.post_process)
            if cfg.post_process and module.depth_net.enabled:
                log.info("post_process=true: the model's flip-augmentation layer blends already; no second blend")
            metric.to(device)
            with torch.no_grad():
                for batch in track(loader, description="evaluating", disable=not cfg.progress_bar):
                    if per_image:
                        images += _image_names(batch)
                    if stereo_baseline is not None:
                        batch["baseline"] = torch.full_like(batch["baseline"], stereo_baseline)
                    baselines.update(round(float(b), 6) for b in batch["baseline"].tolist())
                    batch = {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}
                    module.update_depth_metrics(metric, batch)
        else:
            assert predictions is not None and reading is not None
            check_prediction_count(predictions, loader.dataset)
            for batch in track(loader, description="evaluating", disable=not cfg.progress_bar):
                if per_image:
                    images += _image_names(batch)
                for i, index in enumerate(batch["index"].tolist()):
                    height, width = (int(v) for v in batch["gt_size"][i])
                    gt = batch["gt_depth"][i : i + 1, :, :height, :width]
                    if bool(batch["mirrored"][i]):
                        # The loader mirrors an `r` line's sample; a prediction file holds maps of the images as
                        # they are on disk, and the crop is a region of that image.
                        gt = gt.flip(-1)
                    pred_map = predictions.item(index)
                    try:
                        pred = prediction_depth(pred_map, reading["kind"], reading["pred_depth_scale"], (height, width))
                        metric.update(pred, gt)
                    except ValueError as error:
                        raise DataError(f"{predictions.label} map {index}: {error}") from None
    values = {k: float(v) for k, v in metric.compute().items()}
    result = {
        "metrics": values,
        "protocol": {
            "crop": crop,
            "min_depth": float(cfg.min_depth),
            "max_depth": float(cfg.max_depth),
            "median_scaling": alignment == "median",
            "alignment": alignment,
            "post_process": bool(cfg.post_process),
            "split": split,
        },
        "source": str(cfg.checkpoint if cfg.checkpoint is not None else cfg.predictions),
        "name": cfg.name,
    }
    if module is not None:
        # The setting under its own key (None: the calibration), as the table drivers compare it to reuse a result.
        result["protocol"]["stereo_baseline_m"] = stereo_baseline
        result["protocol"]["stereo_baselines_used_m"] = sorted(baselines)
        result["protocol"]["flip_blend"] = _flip_blend(module, bool(cfg.post_process))
    if reading is not None:
        result["predictions"] = reading
    if per_image:
        result["per_image"] = PER_IMAGE_FILE
    output_dir = create_output_dir(cfg.output_dir)
    if per_image:
        write_per_image_csv(output_dir / PER_IMAGE_FILE, images, metric.per_image_errors())
    (output_dir / "depth_metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    row = "| " + " | ".join([str(cfg.name)] + [f"{values[k]:.3f}" for k in METRIC_KEYS]) + " |"
    header = "| | " + " | ".join(METRIC_KEYS) + " |\n|---|" + "---|" * len(METRIC_KEYS)
    (output_dir / "depth_metrics.md").write_text(header + "\n" + row + "\n")
    return result
