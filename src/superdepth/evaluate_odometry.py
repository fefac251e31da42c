"""Odometry evaluation (``superdepth-eval task=odometry``): the paper's Table 2 from a pose-stage checkpoint.

The pose net runs over every frame of each sequence; its motions between consecutive frames are chained into a
trajectory of the left colour camera, which is expressed in camera 0's frame (the frame of ``poses/XX.txt``)
and scored against the ground truth with the KITTI devkit's t_rel / r_rel (Geiger et al., CVPR 2012) and the
absolute trajectory error. ``predictions=FOLDER`` scores another method's ``FOLDER/XX.txt`` (KITTI poses
format, camera 0) instead of a checkpoint.

Snippets are those the pose net was trained on (the checkpoint's ``data.context_offsets``, e.g. ``[-1, 1]``
for the paper's 3-frame net); ``T_target_to_context`` of the ``+1`` context frame gives the motion from frame
``t`` to ``t + 1``, and the ``-1`` frame of target 1 fills in the first step.

Beside the model, every evaluation scores the **constant-velocity baseline** with the same metrics: the mean
ground-truth frame-to-frame motion of the data config's ``train_sequences`` (camera 0, every step of every
train sequence with a poses file), applied at every frame of each evaluated sequence (:func:`constant_velocity_motion`).
A model that has learned nothing beyond the average motion of its training drives scores about this.

Writes into ``output_dir``: ``odometry_metrics.json``, ``odometry_table.md``, ``trajectories/XX.txt``
(cam-to-first-cam, KITTI poses format), ``baselines/constant_velocity/XX.txt`` (the baseline's, same format)
and ``plots/XX.png`` (top-down x-z view: GT, prediction, baseline).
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

from superdepth.checkpoint import load_module, resolve_device
from superdepth.config import evaluation_data_config
from superdepth.errors import ConfigError, DataError
from superdepth.output_folder import check_output_dir, create_output_dir

__all__ = [
    "constant_velocity_baseline",
    "constant_velocity_motion",
    "constant_velocity_note",
    "constant_velocity_trajectory",
    "evaluate_odometry",
    "mean_motion",
    "odometry_table_markdown",
    "plot_trajectory",
    "predict_sequence_poses",
    "predict_trajectory",
    "sequence_roles",
    "training_motions",
    "write_kitti_poses",
]

log = logging.getLogger(__name__)

ROLES = ("train", "test", "other")
AVERAGE_ROWS = (("train", "Train avg"), ("test", "Test avg"), ("overall", "Overall avg"))
CONSTANT_VELOCITY = "constant_velocity"
# How the mean rotation of the baseline is taken (recorded in the json).
ROTATION_MEAN = "chordal L2 mean: the mean of the rotation matrices projected onto SO(3) (SVD, det +1)"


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


def plot_trajectory(
    path: str | Path, gt: np.ndarray, pred: np.ndarray, title: str, baseline: np.ndarray | None = None
) -> Path:
    """Top-down view (x right, z forward, metres) of ``(N, 4, 4)`` ground-truth and predicted poses, and of the
    constant-velocity ``baseline`` when given (dashed), as a PNG."""
    # Here, not at the top: importing this module must not switch matplotlib's backend, and superdepth-eval
    # would pay ~0.45 s at start-up for pyplot, which only the plots need.
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt  # after matplotlib.use("Agg")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(figsize=(6, 6))
    axes.plot(gt[:, 0, 3], gt[:, 2, 3], color="black", linewidth=1.5, label="ground truth")
    axes.plot(pred[:, 0, 3], pred[:, 2, 3], color="tab:red", linewidth=1.2, label="prediction")
    if baseline is not None:
        axes.plot(
            baseline[:, 0, 3],
            baseline[:, 2, 3],
            color="tab:blue",
            linewidth=1.0,
            linestyle="--",
            label="constant velocity",
        )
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
        raise ConfigError("sequences: none given and the data config has no train_sequences / test_sequences")
    roles: dict[str, str] = {}
    for name in chosen:
        roles[name] = "test" if name in test else "train" if name in train else "other"
    return roles


def odometry_table_markdown(result: Mapping[str, Any], name: str = "model") -> str:
    """Table 2 layout: one row per sequence, then the train / test / overall averages (rows without sequences
    are left out); the model's columns, then the constant-velocity baseline's (``const. vel.``) when it was
    scored, and a note on the baseline's motion or why it was skipped."""

    def cell(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}"

    def cells(entry: Mapping[str, Any]) -> list[str]:
        return [cell(entry["t_rel"]), cell(entry["r_rel"]), cell(entry["ate"])]

    baseline = (result.get("baselines") or {}).get(CONSTANT_VELOCITY)
    metrics = ("t_rel (%)", "r_rel (°/100 m)", "ATE (m)")
    header = ["Seq", "split", *(f"{name} {m}" for m in metrics)]
    if baseline is not None:
        header += [f"const. vel. {m}" for m in metrics]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for sequence, entry in result["sequences"].items():
        row = [sequence, entry["role"], *cells(entry)]
        if baseline is not None:
            row += cells(baseline["sequences"][sequence])
        lines.append("| " + " | ".join(row) + " |")
    for key, label in AVERAGE_ROWS:
        average = result["averages"][key]
        if average["sequences"]:
            row = [f"**{label}**", "", *cells(average)]
            if baseline is not None:
                row += cells(baseline["averages"][key])
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n\n" + constant_velocity_note(result) + "\n"


def constant_velocity_note(result: Mapping[str, Any]) -> str:
    """One sentence on the constant-velocity baseline of an evaluation result: its motion, or why it is absent."""
    baseline = (result.get("baselines") or {}).get(CONSTANT_VELOCITY)
    if baseline is None:
        reason = (result.get("baselines_skipped") or {}).get(CONSTANT_VELOCITY, "not computed")
        return f"Constant-velocity baseline: skipped ({reason})."
    motion = baseline["motion"]
    return (
        f"Constant-velocity baseline (const. vel.): the mean ground-truth frame-to-frame motion of train "
        f"sequence(s) {', '.join(motion['train_sequences'])} ({motion['steps']} steps: "
        f"{motion['speed_m_per_frame']:.3f} m and {motion['rotation_angle_deg']:.3f}° per frame), applied at "
        f"every frame."
    )


def _sequence_name(sequence: str | int) -> str:
    text = str(sequence)
    if not text.isdigit():
        raise ConfigError(f"an odometry sequence is a number such as '09', got {sequence!r}")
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


def _project_to_so3(matrix: np.ndarray) -> np.ndarray:
    """The rotation nearest to a ``(3, 3)`` matrix in the Frobenius norm (``U diag(1, 1, det) V^T`` of its SVD)."""
    u, _, vt = np.linalg.svd(matrix)
    sign = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, sign]) @ vt


def mean_motion(relative: np.ndarray) -> np.ndarray:
    """The mean of ``(M, 4, 4)`` rigid motions as one ``(4, 4)`` motion.

    Translation: the arithmetic mean (metres). Rotation: the chordal L2 mean, the arithmetic mean of the
    rotation matrices projected back onto SO(3) (:func:`_project_to_so3`); for rotations about one axis it is
    the rotation by their mean angle (up to angle spreads of 180 degrees), and it needs no log map.
    """
    array = np.asarray(relative, dtype=np.float64)
    if array.ndim != 3 or array.shape[1:] != (4, 4) or len(array) == 0:
        raise ValueError(f"relative motions must have shape (M, 4, 4) with M >= 1, got {array.shape}")
    motion = np.eye(4)
    motion[:3, :3] = _project_to_so3(array[:, :3, :3].mean(axis=0))
    motion[:3, 3] = array[:, :3, 3].mean(axis=0)
    return motion


def training_motions(root: str | Path, sequences: Sequence[str | int]) -> tuple[np.ndarray, list[str], list[str]]:
    """Ground-truth frame-to-frame motions ``inv(P_i) @ P_{i+1}`` of camera 0 over every step of ``sequences``.

    Reads ``<root>/poses/XX.txt`` only (no images). Returns ``(M, 4, 4)`` float64 motions (camera ``i + 1`` to
    camera ``i``, metres; ``M = 0`` when none), the sequences read, and those without a poses file.
    """
    # superdepth.data.kitti pulls in kornia (~0.3 s): kept off the start-up of superdepth-eval
    from superdepth.data.kitti.odometry import OdometryLayout, read_poses

    layout = OdometryLayout(root)
    motions, used, missing = [], [], []
    for name in (_sequence_name(s) for s in sequences):
        path = layout.poses_path(name)
        if not path.is_file():
            missing.append(name)
            continue
        poses = read_poses(path)
        if len(poses) >= 2:
            motions.append(np.linalg.inv(poses[:-1]) @ poses[1:])
            used.append(name)
    return (np.concatenate(motions) if motions else np.zeros((0, 4, 4))), used, missing


def constant_velocity_trajectory(motion: np.ndarray, num_frames: int) -> np.ndarray:
    """``(num_frames, 4, 4)`` poses of a camera that makes ``motion`` (``(4, 4)``, camera ``i + 1`` to ``i``) at
    every frame: ``P_0 = I``, ``P_{i+1} = P_i @ motion``."""
    if num_frames < 1:
        raise ValueError(f"num_frames must be >= 1, got {num_frames}")
    poses = np.empty((num_frames, 4, 4))
    poses[0] = np.eye(4)
    for i in range(1, num_frames):
        poses[i] = poses[i - 1] @ motion
    return poses


def constant_velocity_motion(
    root: str | Path, train_sequences: Sequence[str | int] | None
) -> tuple[dict[str, Any] | None, str | None]:
    """The baseline's motion: :func:`mean_motion` of the train sequences' :func:`training_motions`.

    Returns ``(record, None)``, ``record`` holding ``matrix`` (4x4 nested lists), ``translation_m`` (3,),
    ``speed_m_per_frame``, ``rotation_angle_deg`` (per frame), ``rotation_axis`` (unit (3,) or ``None``),
    ``rotation_mean``, ``train_sequences`` (read), ``missing_poses``, ``steps``; or ``(None, reason)`` when no
    train sequence has a poses file with two or more poses.
    """
    names = [_sequence_name(s) for s in (train_sequences or [])]
    if not names:
        return None, "the data config has no train_sequences"
    relative, used, missing = training_motions(root, names)
    if not used:
        return None, (
            f"no train sequence has ground-truth poses with two or more frames (train_sequences "
            f"{', '.join(names)}; no {Path(root) / 'poses'}/XX.txt for {', '.join(missing) or 'none'})"
        )
    motion = mean_motion(relative)
    angle = float(np.arccos(np.clip((np.trace(motion[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    skew = motion[:3, :3] - motion[:3, :3].T
    axis = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    record = {
        "matrix": motion.tolist(),
        "translation_m": motion[:3, 3].tolist(),
        "speed_m_per_frame": float(np.linalg.norm(motion[:3, 3])),
        "rotation_angle_deg": float(np.degrees(angle)),
        "rotation_axis": (axis / np.linalg.norm(axis)).tolist() if np.linalg.norm(axis) > 1e-12 else None,
        "rotation_mean": ROTATION_MEAN,
        "train_sequences": used,
        "missing_poses": missing,
        "steps": int(len(relative)),
    }
    return record, None


def _trajectory_scores(
    gt: np.ndarray, pred: np.ndarray, lengths: Sequence[float], step: int, align: str, segments: bool
) -> dict[str, Any]:
    """t_rel / r_rel (``None`` unless ``segments``), segment counts and ATE of one ``(N, 4, 4)`` prediction."""
    # superdepth.metrics pulls in torchmetrics (~1.4 s): kept off the start-up of superdepth-eval
    from superdepth.metrics.odometry import absolute_trajectory_error, kitti_odometry_errors

    if segments:
        errors = kitti_odometry_errors(gt, pred, lengths=lengths, step=step)
    else:
        errors = {"t_rel": None, "r_rel": None, "num_segments": 0, "per_length": {}}
    ate = absolute_trajectory_error(gt, pred, alignment=align)
    return {
        "t_rel": errors["t_rel"],
        "r_rel": errors["r_rel"],
        "num_segments": errors["num_segments"],
        "per_length": {str(k): v for k, v in errors["per_length"].items()},
        "ate": ate["rmse"],
        "ate_stats": ate,
    }


def constant_velocity_baseline(
    root: str | Path,
    train_sequences: Sequence[str | int] | None,
    ground_truth: Mapping[str, tuple[str, np.ndarray, bool]],
    lengths: Sequence[float],
    step: int,
    align: str,
) -> tuple[dict[str, Any] | None, str | None, dict[str, np.ndarray]]:
    """Score the constant-velocity baseline on every evaluated sequence.

    Args:
        root: the odometry root (``poses/XX.txt`` of the train sequences).
        train_sequences: the data config's train sequences (the baseline's motion comes from them).
        ground_truth: sequence name -> ``(role, (N, 4, 4) GT poses relative to the first, scored)``, ``scored``
            whether the path is longer than the shortest segment (t_rel / r_rel).
        lengths, step, align: the devkit segments and the ATE alignment, as for the model.

    Returns:
        ``(block, None, trajectories)`` with ``block = {motion, sequences, averages}`` (per sequence ``role``,
        ``t_rel``, ``r_rel``, ``num_segments``, ``per_length``, ``ate``, ``ate_stats``) and the ``(N, 4, 4)``
        trajectories by name; or ``(None, reason, {})`` when no train sequence has poses.
    """
    motion, reason = constant_velocity_motion(root, train_sequences)
    if motion is None:
        return None, reason, {}
    matrix = np.asarray(motion["matrix"])
    trajectories = {name: constant_velocity_trajectory(matrix, len(gt)) for name, (_, gt, _) in ground_truth.items()}
    sequences = {
        name: {"role": role, **_trajectory_scores(gt, trajectories[name], lengths, step, align, scored)}
        for name, (role, gt, scored) in ground_truth.items()
    }
    return {"motion": motion, "sequences": sequences, "averages": _averages(sequences)}, None, trajectories


def evaluate_odometry(cfg: DictConfig) -> dict[str, Any]:
    """Score a pose-stage checkpoint (or a folder of KITTI poses files) per sequence; returns the json's content.

    ``cfg`` is the composed ``eval`` config (``task=odometry``): ``checkpoint`` or ``predictions``,
    ``sequences`` (``None``: the data config's train then test sequences), ``align``, ``segment_lengths``,
    ``segment_step``, ``plots``, ``output_dir``, ``name``. Per sequence the dict holds ``role``, ``frames``,
    ``length_m``, ``t_rel`` (%), ``r_rel`` (deg / 100 m), both ``None`` for a path no longer than the shortest
    segment, ``num_segments``, ``per_length``, ``ate`` (RMSE, m) and ``ate_stats``; ``averages`` holds the
    unweighted ``train`` / ``test`` / ``overall`` means over sequences. ``baselines.constant_velocity`` holds
    the constant-velocity baseline scored the same way (:func:`constant_velocity_baseline`: ``motion``,
    ``sequences``, ``averages``), or ``None`` with the reason in ``baselines_skipped.constant_velocity``;
    ``data`` the evaluation data's root and train / test sequences.
    """
    # superdepth.data.kitti pulls in kornia (~0.3 s): kept off the start-up of superdepth-eval
    from superdepth.data.kitti.odometry import OdometrySequence

    # superdepth.metrics pulls in torchmetrics (~1.4 s): kept off the start-up of superdepth-eval
    from superdepth.metrics.odometry import relative_to_first

    if (cfg.checkpoint is None) == (cfg.predictions is None):
        raise ConfigError("evaluate: give exactly one of checkpoint=PATH and predictions=FOLDER (of XX.txt poses)")
    device = resolve_device(cfg.get("device"))
    module, run_cfg = load_module(cfg.checkpoint, map_location=device) if cfg.checkpoint is not None else (None, None)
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
        sequences[name] = {
            "role": role,
            "frames": int(len(gt)),
            "length_m": length,
            **_trajectory_scores(gt, pred, lengths, step, align, scored),
        }
        ground_truth[name], predicted[name] = (role, gt, scored), pred
        write_kitti_poses(output_dir / "trajectories" / f"{name}.txt", pred)

    baseline, skipped, baseline_poses = constant_velocity_baseline(
        datamodule.root, train_sequences, ground_truth, lengths, step, align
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
            "units": {"t_rel": "%", "r_rel": "deg / 100 m", "ate": "m (RMSE)", "length_m": "m"},
            "frame": "camera 0 (poses/XX.txt), relative to the first frame",
        },
        "data": {
            "root": str(datamodule.root),
            "train_sequences": [_sequence_name(s) for s in train_sequences],
            "test_sequences": [_sequence_name(s) for s in test_sequences],
        },
        "sequences": sequences,
        "averages": _averages(sequences),
        "baselines": {CONSTANT_VELOCITY: baseline},
        "baselines_skipped": {CONSTANT_VELOCITY: skipped} if baseline is None else {},
    }
    if baseline is not None:
        for key, label in AVERAGE_ROWS:
            average = baseline["averages"][key]
            if average["sequences"]:
                log.info(
                    "constant-velocity baseline, %s: t_rel %s r_rel %s ate %s",
                    label,
                    *(("-" if average[k] is None else f"{average[k]:.4f}") for k in ("t_rel", "r_rel", "ate")),
                )
    create_output_dir(output_dir)
    (output_dir / "odometry_metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    (output_dir / "odometry_table.md").write_text(odometry_table_markdown(result, str(cfg.name)))
    return result
