"""Odometry evaluation (``superdepth-eval task=odometry``): the paper's Table 2 from a pose-stage checkpoint.

The pose net runs over every frame of each sequence; its motions between consecutive frames are chained into a
trajectory of the left colour camera, which is expressed in camera 0's frame (the frame of ``poses/XX.txt``)
and scored against the ground truth with the KITTI devkit's t_rel / r_rel (REFERENCE.md section 5) and the
absolute trajectory error. ``predictions=FOLDER`` scores another method's ``FOLDER/XX.txt`` (KITTI poses
format, camera 0) instead of a checkpoint.

Snippets are those the pose net was trained on (the checkpoint's ``data.context_offsets``, e.g. ``[-1, 1]``
for the paper's 3-frame net); ``T_target_to_context`` of the ``+1`` context frame gives the motion from frame
``t`` to ``t + 1``, and the ``-1`` frame of target 1 fills in the first step.

Writes into ``output_dir``: ``odometry_metrics.json``, ``odometry_table.md``, ``trajectories/XX.txt``
(cam-to-first-cam, KITTI poses format) and ``plots/XX.png`` (top-down x-z view, prediction and GT).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

__all__ = [
    "evaluate_odometry",
    "odometry_table_markdown",
    "plot_trajectory",
    "predict_sequence_poses",
    "predict_trajectory",
    "sequence_roles",
    "write_kitti_poses",
]

log = logging.getLogger(__name__)

ROLES = ("train", "test", "other")
AVERAGE_ROWS = (("train", "Train avg"), ("test", "Test avg"), ("overall", "Overall avg"))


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


def write_kitti_poses(path: str | Path, poses: np.ndarray) -> Path:
    """Write ``(N, 4, 4)`` or ``(N, 3, 4)`` poses as KITTI ``poses/XX.txt``: 12 numbers per line, row-major [R | t]."""
    array = np.asarray(poses, dtype=np.float64)
    if array.ndim != 3 or array.shape[1:] not in ((3, 4), (4, 4)):
        raise ValueError(f"poses must have shape (N, 3, 4) or (N, 4, 4), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"poses for {path} contain {int((~np.isfinite(array)).sum())} non-finite values")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # 17 significant digits: the file reads back to the same float64 values.
    path.write_text("".join(" ".join(f"{v:.17g}" for v in pose[:3].ravel()) + "\n" for pose in array))
    return path


def plot_trajectory(path: str | Path, gt: np.ndarray, pred: np.ndarray, title: str) -> Path:
    """Top-down view (x right, z forward, metres) of ``(N, 4, 4)`` ground-truth and predicted poses, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(figsize=(6, 6))
    axes.plot(gt[:, 0, 3], gt[:, 2, 3], color="black", linewidth=1.5, label="ground truth")
    axes.plot(pred[:, 0, 3], pred[:, 2, 3], color="tab:red", linewidth=1.2, label="prediction")
    axes.plot([gt[0, 0, 3]], [gt[0, 2, 3]], marker="o", color="black", linestyle="none", label="start")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("z (m)")
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_title(title)
    axes.legend(loc="best")
    axes.grid(True, linewidth=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def sequence_roles(
    sequences: Sequence[str | int] | None,
    train_sequences: Sequence[str | int] | None,
    test_sequences: Sequence[str | int] | None,
) -> dict[str, str]:
    """Sequence name (``"09"``) -> ``"train"`` / ``"test"`` / ``"other"``; ``sequences=None``: train then test ones."""
    train = [_sequence_name(s) for s in (train_sequences or [])]
    test = [_sequence_name(s) for s in (test_sequences or [])]
    chosen = [_sequence_name(s) for s in sequences] if sequences is not None else train + test
    if not chosen:
        raise ValueError("sequences: none given and the data config has no train_sequences / test_sequences")
    roles: dict[str, str] = {}
    for name in chosen:
        roles[name] = "test" if name in test else "train" if name in train else "other"
    return roles


def odometry_table_markdown(result: Mapping[str, Any], name: str = "model") -> str:
    """Table 2 layout: one row per sequence, then the train / test / overall averages (empty where none)."""
    def cell(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}"

    lines = [
        f"| Seq ({name}) | split | t_rel (%) | r_rel (°/100 m) | ATE (m) |",
        "|---|---|---|---|---|",
    ]
    for sequence, entry in result["sequences"].items():
        lines.append(f"| {sequence} | {entry['role']} | {cell(entry['t_rel'])} | {cell(entry['r_rel'])} | "
                     f"{cell(entry['ate'])} |")
    for key, label in AVERAGE_ROWS:
        average = result["averages"][key]
        if average["sequences"]:
            lines.append(f"| **{label}** | | {cell(average['t_rel'])} | {cell(average['r_rel'])} | "
                         f"{cell(average['ate'])} |")
    return "\n".join(lines) + "\n"


def _sequence_name(sequence: str | int) -> str:
    text = str(sequence)
    if not text.isdigit():
        raise ValueError(f"an odometry sequence is a number such as '09', got {sequence!r}")
    return f"{int(text):02d}"


def _mean(values: list[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return float(np.mean(present)) if present else None


def _averages(sequences: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Unweighted means over sequences, as the paper's Train / Test / Avg rows."""
    groups = {
        "train": [s for s, e in sequences.items() if e["role"] == "train"],
        "test": [s for s, e in sequences.items() if e["role"] == "test"],
        "overall": list(sequences),
    }
    return {
        key: {
            "t_rel": _mean([sequences[s]["t_rel"] for s in names]),
            "r_rel": _mean([sequences[s]["r_rel"] for s in names]),
            "ate": _mean([sequences[s]["ate"] for s in names]),
            "sequences": names,
        }
        for key, names in groups.items()
    }


def _odometry_data_config(cfg: DictConfig, run_cfg: DictConfig | None) -> DictConfig:
    from superdepth.evaluate import _data_config

    data = _data_config(cfg, run_cfg)
    if data.get("layout") != "odometry":
        raise ValueError(
            f"task=odometry needs data in the KITTI odometry layout (data.layout=odometry), got "
            f"layout={data.get('layout')!r}: add data=kitti_odometry (data.root=...) or data=synthetic_odometry"
        )
    return data


def _pose_stage_module(module: Any, path: str) -> Any:
    if getattr(module, "pose_net", None) is None or getattr(module, "stage", None) != "pose":
        raise ValueError(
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
    from rich.progress import track
    from torch.utils.data import DataLoader

    from superdepth.data.datamodule import collate_samples
    from superdepth.data.kitti.odometry import KittiOdometryDataset

    offsets = [int(o) for o in context_offsets]
    if len(offsets) != pose_net.num_context:
        raise ValueError(
            f"context_offsets {offsets} do not match the pose net's num_context={pose_net.num_context}"
        )
    frames = sequence.frames
    if len(frames) < 2 or frames != list(range(len(frames))):
        raise ValueError(f"sequence {sequence.name}: frames must be 0 .. N-1 (N >= 2) without gaps, got "
                         f"{len(frames)} frames" + (f" from {frames[0]} to {frames[-1]}" if frames else ""))
    dataset = KittiOdometryDataset(
        sequence.layout.root, sequences=[sequence.name], height=height, width=width,
        context_offsets=offsets, edge_policy="drop", flip_probability=0.0,
    )
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=num_workers,
                        collate_fn=collate_samples)
    batches = track(loader, description=f"sequence {sequence.name}", disable=not progress)
    camera2 = predict_sequence_poses(pose_net, batches, offsets, len(frames))
    # The pose net sees the left colour camera (2); the poses files and the devkit use camera 0.
    cam2_to_cam0 = sequence.calibration.camera_to_cam0(2)
    return cam2_to_cam0 @ camera2 @ np.linalg.inv(cam2_to_cam0)


def _read_prediction_file(folder: Path, name: str, num_frames: int) -> np.ndarray:
    from superdepth.data.kitti.odometry import read_poses

    path = folder / f"{name}.txt"
    if not path.is_file():
        raise FileNotFoundError(f"predictions={folder}: no poses file {path} for sequence {name}")
    poses = read_poses(path)
    if len(poses) != num_frames:
        raise ValueError(f"{path}: {len(poses)} poses, but sequence {name} has {num_frames} ground-truth poses")
    return poses


def evaluate_odometry(cfg: DictConfig) -> dict[str, Any]:
    """Score a pose-stage checkpoint (or a folder of KITTI poses files) per sequence; returns the json's content.

    ``cfg`` is the composed ``eval`` config (``task=odometry``): ``checkpoint`` or ``predictions``,
    ``sequences`` (``None``: the data config's train then test sequences), ``align``, ``segment_lengths``,
    ``segment_step``, ``plots``, ``output_dir``, ``name``. Per sequence the dict holds ``role``, ``frames``,
    ``length_m``, ``t_rel`` (%), ``r_rel`` (deg / 100 m), both ``None`` for a path no longer than the shortest
    segment, ``num_segments``, ``per_length``, ``ate`` (RMSE, m) and ``ate_stats``; ``averages`` holds the
    unweighted ``train`` / ``test`` / ``overall`` means over sequences.
    """
    import hydra

    from superdepth.checkpoint import load_module, resolve_device
    from superdepth.data.kitti.odometry import OdometrySequence, read_poses
    from superdepth.metrics.odometry import absolute_trajectory_error, kitti_odometry_errors, relative_to_first

    if (cfg.checkpoint is None) == (cfg.predictions is None):
        raise ValueError("evaluate: give exactly one of checkpoint=PATH and predictions=FOLDER (of XX.txt poses)")
    device = resolve_device(cfg.get("device"))
    module, run_cfg = (load_module(cfg.checkpoint, map_location=device) if cfg.checkpoint is not None else (None, None))
    if module is not None:
        _pose_stage_module(module, str(cfg.checkpoint))
    predictions = Path(cfg.predictions).expanduser() if cfg.predictions is not None else None
    if predictions is not None and not predictions.is_dir():
        raise FileNotFoundError(f"predictions={predictions}: no such folder (task=odometry reads FOLDER/XX.txt)")
    data = _odometry_data_config(cfg, run_cfg)
    datamodule = hydra.utils.instantiate(data)
    datamodule.prepare_data()  # renders the synthetic world on first use
    lengths = [float(v) for v in cfg.segment_lengths]
    roles = sequence_roles(cfg.sequences, data.get("train_sequences"), data.get("test_sequences"))
    output_dir = Path(cfg.output_dir)

    sequences: dict[str, dict[str, Any]] = {}
    for name, role in roles.items():
        sequence = OdometrySequence(datamodule.root, name)
        if not sequence.has_poses:
            raise FileNotFoundError(f"sequence {name}: no ground-truth poses file {sequence.layout.poses_path(name)}")
        gt = relative_to_first(read_poses(sequence.layout.poses_path(name)))
        if module is not None:
            pred = predict_trajectory(
                module.pose_net, sequence, run_cfg.data.context_offsets, datamodule.height, datamodule.width,
                batch_size=int(cfg.batch_size), num_workers=int(cfg.num_workers), progress=bool(cfg.progress_bar),
            )
            if len(pred) != len(gt):
                raise ValueError(f"sequence {name}: {len(sequence.frames)} images but {len(gt)} ground-truth poses")
        else:
            pred = relative_to_first(_read_prediction_file(predictions, name, len(gt)))
        length = float(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum())
        if length > min(lengths):
            errors = kitti_odometry_errors(gt, pred, lengths=lengths, step=int(cfg.segment_step))
        else:
            log.warning("sequence %s: %.1f m is not longer than the shortest segment (%g m); no t_rel / r_rel",
                        name, length, min(lengths))
            errors = {"t_rel": None, "r_rel": None, "num_segments": 0, "per_length": {}}
        ate = absolute_trajectory_error(gt, pred, alignment=str(cfg.align))
        sequences[name] = {
            "role": role, "frames": int(len(gt)), "length_m": length,
            "t_rel": errors["t_rel"], "r_rel": errors["r_rel"], "num_segments": errors["num_segments"],
            "per_length": {str(k): v for k, v in errors["per_length"].items()},
            "ate": ate["rmse"], "ate_stats": ate,
        }
        write_kitti_poses(output_dir / "trajectories" / f"{name}.txt", pred)
        if cfg.plots:
            plot_trajectory(output_dir / "plots" / f"{name}.png", gt, pred, f"sequence {name} ({role})")

    result = {
        "task": "odometry",
        "name": cfg.name,
        "source": str(cfg.checkpoint if cfg.checkpoint is not None else predictions),
        "protocol": {
            "segment_lengths": lengths, "segment_step": int(cfg.segment_step), "align": str(cfg.align),
            "units": {"t_rel": "%", "r_rel": "deg / 100 m", "ate": "m (RMSE)", "length_m": "m"},
            "frame": "camera 0 (poses/XX.txt), relative to the first frame",
        },
        "sequences": sequences,
        "averages": _averages(sequences),
    }
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / "odometry_metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    (output_dir / "odometry_table.md").write_text(odometry_table_markdown(result, str(cfg.name)))
    return result
