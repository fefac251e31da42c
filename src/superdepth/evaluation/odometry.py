"""Odometry evaluation (``superdepth-eval task=odometry``): the paper's Table 2 from a pose-stage checkpoint.

The pose net runs over every frame of each sequence; its motions between consecutive frames are chained into a
trajectory of the left colour camera, which is expressed in camera 0's frame (the frame of ``poses/XX.txt``)
and scored against the ground truth with the KITTI devkit's t_rel / r_rel (Geiger et al., CVPR 2012), the
absolute trajectory error and SfMLearner's snippet ATE (Zhou et al., CVPR 2017; every window of
``snippet_length`` frames, :mod:`superdepth.evaluation.odometry_scores`). ``predictions=FOLDER`` scores another
method's ``FOLDER/XX.txt`` (KITTI poses format, camera 0) instead of a checkpoint.

Snippets are those the pose net was trained on (the checkpoint's ``data.context_offsets``, e.g. ``[-1, 1]``
for the paper's 3-frame net); ``T_target_to_context`` of the ``+1`` context frame gives the motion from frame
``t`` to ``t + 1``, and the ``-1`` frame of target 1 fills in the first step.

Beside the model, every evaluation scores the constant-velocity baseline with the same metrics
(:mod:`superdepth.evaluation.constant_velocity`).

Writes into ``output_dir`` (:mod:`superdepth.evaluation.odometry_report`): ``odometry_metrics.json``,
``odometry_table.md``, ``trajectories/XX.txt`` (cam-to-first-cam, KITTI poses format),
``baselines/constant_velocity/XX.txt`` (the baseline's, same format) and ``plots/XX.png`` (top-down x-z view: GT,
prediction, baseline).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig
from rich.progress import track
from torch.utils.data import DataLoader

from superdepth.config import evaluation_data_config
from superdepth.errors import ConfigError, DataError
from superdepth.evaluation.common import model_or_predictions
from superdepth.evaluation.constant_velocity import CONSTANT_VELOCITY, constant_velocity_baseline
from superdepth.evaluation.odometry_report import odometry_table_markdown, plot_trajectory, write_kitti_poses
from superdepth.evaluation.odometry_scores import (
    AVERAGE_ROWS,
    ODOMETRY_METRIC_KEYS,
    averages,
    sequence_name,
    sequence_roles,
    trajectory_scores,
)
from superdepth.output_folder import check_output_dir, create_output_dir

__all__ = ["evaluate_odometry", "predict_sequence_poses", "predict_trajectory"]

log = logging.getLogger(__name__)


def predict_sequence_poses(
    pose_net: torch.nn.Module, loader: Iterable[Mapping[str, Any]], context_offsets: Sequence[int], num_frames: int
) -> np.ndarray:
    """Chain a pose net's frame-to-frame motions over one sequence.

    Args:
        pose_net: ``pose_net(image (B, 3, H, W), context (B, N, 3, H, W))`` -> ``PoseOutput`` whose
            ``transforms`` (B, N, 4, 4) are ``T_target_to_context`` (target-camera points to context-camera
            points, metres).
        loader: batches of the sequence's samples (``image``, ``context`` in ``context_offsets`` order,
            ``frame`` the target frame index), every frame of frames ``0 .. num_frames - 1`` as a target
            where its context exists.
        context_offsets: the frame offsets of ``context``; must contain ``1`` or ``-1``.
        num_frames: frames in the sequence.

    Returns:
        ``(num_frames, 4, 4)`` float64 target-camera-to-first-target-camera poses (``P_0 = I``).
    """
    # superdepth.geometry pulls in kornia (~0.3 s): kept off the start-up of superdepth-eval
    from superdepth.geometry.pose import chain_relative_poses, invert_pose

    offsets = [int(o) for o in context_offsets]
    if 1 not in offsets and -1 not in offsets:
        raise ValueError(f"context_offsets must contain 1 or -1 to give frame-to-frame motion, got {offsets}")
    if num_frames < 2:
        raise ValueError(f"num_frames must be >= 2 for a trajectory, got {num_frames}")
    # relative[i] = inv(P_i) @ P_{i+1} (camera i+1 to camera i), the convention of chain_relative_poses.
    forward: dict[int, torch.Tensor] = {}
    backward: dict[int, torch.Tensor] = {}
    device = next(pose_net.parameters()).device
    with torch.no_grad():
        for batch in loader:
            transforms = pose_net(batch["image"].to(device), batch["context"].to(device)).transforms
            # float64 before chaining: a thousand float32 products would drift off SO(3).
            transforms = transforms.detach().to("cpu", torch.float64)
            for b, frame in enumerate(batch["frame"].tolist()):
                for j, offset in enumerate(offsets):
                    if offset == 1:  # T_{t -> t+1} = inv(P_{t+1}) @ P_t
                        forward[frame] = invert_pose(transforms[b, j])
                    elif offset == -1:  # T_{t -> t-1} = inv(P_{t-1}) @ P_t = relative[t - 1]
                        backward[frame - 1] = transforms[b, j]
    missing = [i for i in range(num_frames - 1) if i not in forward and i not in backward]
    if missing:
        raise ValueError(
            f"no pose-net estimate of the motion from frame {missing[0]} to {missing[0] + 1} "
            f"({len(missing)} of {num_frames - 1} steps missing); the loader must cover every frame"
        )
    relative = torch.stack([forward[i] if i in forward else backward[i] for i in range(num_frames - 1)])
    return chain_relative_poses(relative).numpy()


def _odometry_data_config(cfg: DictConfig, run_cfg: DictConfig | None) -> DictConfig:
    data = evaluation_data_config(cfg, run_cfg)
    if data.get("layout") != "odometry":
        raise ConfigError(
            f"task=odometry needs data in the KITTI odometry layout (data.layout=odometry), got "
            f"layout={data.get('layout')!r}: add data=kitti_odometry (data.root=...) or data=synthetic_odometry"
        )
    _warn_other_world(data, run_cfg)
    return data


def _warn_other_world(data: DictConfig, run_cfg: DictConfig | None) -> None:
    """Warn when the evaluation data is a synthetic world other than the one the checkpoint was trained on."""
    if run_cfg is None or data.get("world") is None or run_cfg.data.get("world") is None:
        return
    evaluated, trained = str(data.world_root), str(run_cfg.data.world_root)
    if evaluated != trained:
        log.warning(
            "the checkpoint was trained on the synthetic world in %s, but data= reads the one in %s: give "
            "the training run's data.world.* overrides (e.g. data.world.odometry_frames=...) to score "
            "the drives it was trained on",
            trained,
            evaluated,
        )


def _pose_stage_module(module: Any, path: str) -> Any:
    if getattr(module, "pose_net", None) is None or getattr(module, "stage", None) != "pose":
        raise ConfigError(
            f"checkpoint={path} is a {getattr(module, 'stage', 'unknown')!r}-stage checkpoint without a trained pose "
            f"net; task=odometry needs a pose-stage checkpoint (train with experiment=paper_pose)"
        )
    return module


def predict_trajectory(
    pose_net: torch.nn.Module,
    sequence: Any,
    context_offsets: Sequence[int],
    height: int,
    width: int,
    batch_size: int = 4,
    num_workers: int = 0,
    progress: bool = False,
) -> np.ndarray:
    """The pose net's trajectory of one :class:`~superdepth.data.kitti.odometry.OdometrySequence`.

    Frames are fed at ``height x width`` (the training resolution) with the snippets ``context_offsets`` the
    net was trained on. Returns ``(N, 4, 4)`` float64 camera-0-to-first-camera-0 poses (the frame of
    ``poses/XX.txt``), metres.
    """
    # superdepth.data.datamodule imports Lightning (~2.5 s): kept off the start-up of superdepth-eval
    from superdepth.data.datamodule import collate_samples
    from superdepth.data.kitti.odometry import KittiOdometryDataset  # pulls in kornia (~0.3 s): same reason

    offsets = [int(o) for o in context_offsets]
    if len(offsets) != pose_net.num_context:
        raise ValueError(f"context_offsets {offsets} do not match the pose net's num_context={pose_net.num_context}")
    frames = sequence.frames
    if len(frames) < 2 or frames != list(range(len(frames))):
        raise ValueError(
            f"sequence {sequence.name}: frames must be 0 .. N-1 (N >= 2) without gaps, got "
            f"{len(frames)} frames" + (f" from {frames[0]} to {frames[-1]}" if frames else "")
        )
    dataset = KittiOdometryDataset(
        sequence.layout.root,
        sequences=[sequence.name],
        height=height,
        width=width,
        context_offsets=offsets,
        edge_policy="drop",
        flip_probability=0.0,
    )
    loader = DataLoader(
        dataset, batch_size=batch_size, shuffle=False, num_workers=num_workers, collate_fn=collate_samples
    )
    batches = track(loader, description=f"sequence {sequence.name}", disable=not progress)
    camera2 = predict_sequence_poses(pose_net, batches, offsets, len(frames))
    # The pose net sees the left colour camera (2); the poses files and the devkit use camera 0.
    cam2_to_cam0 = sequence.calibration.camera_to_cam0(2)
    return cam2_to_cam0 @ camera2 @ np.linalg.inv(cam2_to_cam0)


def _read_prediction_file(folder: Path, name: str, num_frames: int) -> np.ndarray:
    # superdepth.data.kitti pulls in kornia (~0.3 s): kept off the start-up of superdepth-eval
    from superdepth.data.kitti.odometry import read_poses

    path = folder / f"{name}.txt"
    if not path.is_file():
        raise ConfigError(f"predictions={folder}: no poses file {path} for sequence {name}")
    poses = read_poses(path)
    if len(poses) != num_frames:
        raise DataError(f"{path}: {len(poses)} poses, but sequence {name} has {num_frames} ground-truth poses")
    return poses


def _snippet_length(cfg: DictConfig) -> int | None:
    """``snippet_length``: None (no snippet ATE) or the frames of each window, an integer >= 2."""
    value = cfg.get("snippet_length")
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 2:
        raise ConfigError(
            f"snippet_length={value!r}: the frames of each snippet of the snippet ATE, an integer >= 2 (5: "
            "SfMLearner's protocol), or null for none"
        )
    return value


def evaluate_odometry(cfg: DictConfig) -> dict[str, Any]:
    """Score a pose-stage checkpoint (or a folder of KITTI poses files) per sequence; returns the json's content.

    ``cfg`` is the composed ``eval`` config (``task=odometry``): ``checkpoint`` or ``predictions``,
    ``sequences`` (``None``: the data config's train then test sequences), ``align``, ``segment_lengths``,
    ``segment_step``, ``snippet_length``, ``plots``, ``output_dir``, ``name``. Per sequence the dict holds
    ``role``, ``frames``, ``length_m``, ``t_rel`` (%), ``r_rel`` (deg / 100 m), both ``None`` for a path no longer
    than the shortest segment, ``num_segments``, ``per_length``, ``ate`` (RMSE, m), ``ate_stats``,
    ``snippet_ate`` (m, ``None`` without ``snippet_length`` or for a sequence shorter than it) and
    ``snippet_ate_stats``; ``averages`` holds the unweighted ``train`` / ``test`` / ``overall`` means over
    sequences. ``baselines.constant_velocity`` holds
    the constant-velocity baseline scored the same way (:func:`constant_velocity_baseline`: ``motion``,
    ``sequences``, ``averages``), or ``None`` with the reason in ``baselines_skipped.constant_velocity``;
    ``data`` the evaluation data's root and train / test sequences.
    """
    # superdepth.data.kitti pulls in kornia (~0.3 s): kept off the start-up of superdepth-eval
    from superdepth.data.kitti.odometry import OdometrySequence

    # superdepth.metrics pulls in torchmetrics (~1.4 s): kept off the start-up of superdepth-eval
    from superdepth.metrics.odometry import relative_to_first

    snippet_length = _snippet_length(cfg)  # before the checkpoint loads and the world renders
    module, run_cfg, _ = model_or_predictions(cfg, "predictions=FOLDER (of XX.txt poses)")
    if module is not None:
        _pose_stage_module(module, str(cfg.checkpoint))
    predictions = Path(cfg.predictions).expanduser() if cfg.predictions is not None else None
    if predictions is not None and not predictions.is_dir():
        raise ConfigError(f"predictions={predictions}: no such folder (task=odometry reads FOLDER/XX.txt)")
    data = _odometry_data_config(cfg, run_cfg)
    datamodule = hydra.utils.instantiate(data)
    datamodule.prepare_data()  # renders the synthetic world on first use
    lengths = [float(v) for v in cfg.segment_lengths]
    step, align = int(cfg.segment_step), str(cfg.align)
    train_sequences = list(data.get("train_sequences") or [])
    test_sequences = list(data.get("test_sequences") or [])
    roles = sequence_roles(cfg.sequences, train_sequences, test_sequences)
    output_dir = check_output_dir(cfg.output_dir)

    sequences: dict[str, dict[str, Any]] = {}
    ground_truth: dict[str, tuple[str, np.ndarray, bool]] = {}
    predicted: dict[str, np.ndarray] = {}
    for name, role in roles.items():
        sequence = OdometrySequence(datamodule.root, name)
        if not sequence.has_poses:
            raise DataError(f"sequence {name}: no ground-truth poses file {sequence.layout.poses_path(name)}")
        # cam0_poses checks the file against the sequence: one finite pose per image, no more, no fewer.
        gt = relative_to_first(sequence.layout.cam0_poses(name))
        if module is not None:
            pred = predict_trajectory(
                module.pose_net,
                sequence,
                run_cfg.data.context_offsets,
                datamodule.height,
                datamodule.width,
                batch_size=int(cfg.batch_size),
                num_workers=int(cfg.num_workers),
                progress=bool(cfg.progress_bar),
            )
            if len(pred) != len(gt):
                raise ValueError(f"sequence {name}: {len(sequence.frames)} images but {len(gt)} ground-truth poses")
        else:
            pred = relative_to_first(_read_prediction_file(predictions, name, len(gt)))
        length = float(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum())
        scored = length > min(lengths)
        if not scored:
            log.warning(
                "sequence %s: %.1f m is not longer than the shortest segment (%g m); no t_rel / r_rel",
                name,
                length,
                min(lengths),
            )
        if snippet_length is not None and len(gt) < snippet_length:
            log.warning(
                "sequence %s: %d frames, fewer than snippet_length=%d; no snippet ATE", name, len(gt), snippet_length
            )
        sequences[name] = {
            "role": role,
            "frames": int(len(gt)),
            "length_m": length,
            **trajectory_scores(gt, pred, lengths, step, align, scored, snippet_length),
        }
        ground_truth[name], predicted[name] = (role, gt, scored), pred
        write_kitti_poses(output_dir / "trajectories" / f"{name}.txt", pred)

    baseline, skipped, baseline_poses = constant_velocity_baseline(
        datamodule.root, train_sequences, ground_truth, lengths, step, align, snippet_length
    )
    if baseline is None:
        log.warning("constant-velocity baseline skipped: %s", skipped)
    for name, baseline_trajectory in baseline_poses.items():
        write_kitti_poses(output_dir / "baselines" / CONSTANT_VELOCITY / f"{name}.txt", baseline_trajectory)
    if cfg.plots:
        for name, (role, gt, _) in ground_truth.items():
            plot_trajectory(
                output_dir / "plots" / f"{name}.png",
                gt,
                predicted[name],
                f"sequence {name} ({role})",
                baseline=baseline_poses.get(name),
            )

    result = {
        "task": "odometry",
        "name": cfg.name,
        "source": str(cfg.checkpoint if cfg.checkpoint is not None else predictions),
        "protocol": {
            "segment_lengths": lengths,
            "segment_step": step,
            "align": align,
            "snippet_length": snippet_length,
            "units": {
                "t_rel": "%",
                "r_rel": "deg / 100 m",
                "ate": "m (RMSE)",
                "snippet_ate": "m (per window: sqrt(sum of squared errors) / frames, SfMLearner's)",
                "length_m": "m",
            },
            "frame": "camera 0 (poses/XX.txt), relative to the first frame",
        },
        "data": {
            "root": str(datamodule.root),
            "train_sequences": [sequence_name(s) for s in train_sequences],
            "test_sequences": [sequence_name(s) for s in test_sequences],
        },
        "sequences": sequences,
        "averages": averages(sequences),
        "baselines": {CONSTANT_VELOCITY: baseline},
        "baselines_skipped": {CONSTANT_VELOCITY: skipped} if baseline is None else {},
    }
    if baseline is not None:
        for key, label in AVERAGE_ROWS:
            average = baseline["averages"][key]
            if average["sequences"]:
                log.info(
                    "constant-velocity baseline, %s: t_rel %s r_rel %s ate %s snippet_ate %s",
                    label,
                    *(("-" if average[k] is None else f"{average[k]:.4f}") for k in ODOMETRY_METRIC_KEYS),
                )
    create_output_dir(output_dir)
    (output_dir / "odometry_metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    (output_dir / "odometry_table.md").write_text(odometry_table_markdown(result, str(cfg.name)))
    return result
