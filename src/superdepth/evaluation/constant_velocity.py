"""The constant-velocity baseline that every odometry evaluation scores beside the model.

Its motion is the mean ground-truth frame-to-frame motion of the data config's ``train_sequences`` (camera 0,
every step of every train sequence with a poses file), applied at every frame of each evaluated sequence. A pose
net that has learned nothing beyond the average motion of its training drives scores about this.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from superdepth.evaluation.odometry_scores import averages, sequence_name, trajectory_scores

__all__ = [
    "CONSTANT_VELOCITY",
    "constant_velocity_baseline",
    "constant_velocity_motion",
    "constant_velocity_trajectory",
    "mean_motion",
    "training_motions",
]

CONSTANT_VELOCITY = "constant_velocity"
# How the mean rotation of the baseline is taken (recorded in the json).
ROTATION_MEAN = "chordal L2 mean: the mean of the rotation matrices projected onto SO(3) (SVD, det +1)"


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
    for name in (sequence_name(s) for s in sequences):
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
    names = [sequence_name(s) for s in (train_sequences or [])]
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


def constant_velocity_baseline(
    root: str | Path,
    train_sequences: Sequence[str | int] | None,
    ground_truth: Mapping[str, tuple[str, np.ndarray, bool]],
    lengths: Sequence[float],
    step: int,
    align: str,
    snippet_length: int | None,
) -> tuple[dict[str, Any] | None, str | None, dict[str, np.ndarray]]:
    """Score the constant-velocity baseline on every evaluated sequence.

    Args:
        root: the odometry root (``poses/XX.txt`` of the train sequences).
        train_sequences: the data config's train sequences (the baseline's motion comes from them).
        ground_truth: sequence name -> ``(role, (N, 4, 4) GT poses relative to the first, scored)``, ``scored``
            whether the path is longer than the shortest segment (t_rel / r_rel).
        lengths, step, align, snippet_length: the devkit segments, the ATE alignment and the snippet ATE's
            window, as for the model.

    Returns:
        ``(block, None, trajectories)`` with ``block = {motion, sequences, averages}`` (per sequence ``role``,
        ``t_rel``, ``r_rel``, ``num_segments``, ``per_length``, ``ate``, ``ate_stats``, ``snippet_ate``,
        ``snippet_ate_stats``) and the ``(N, 4, 4)``
        trajectories by name; or ``(None, reason, {})`` when no train sequence has poses.
    """
    motion, reason = constant_velocity_motion(root, train_sequences)
    if motion is None:
        return None, reason, {}
    matrix = np.asarray(motion["matrix"])
    trajectories = {name: constant_velocity_trajectory(matrix, len(gt)) for name, (_, gt, _) in ground_truth.items()}
    sequences = {
        name: {"role": role, **trajectory_scores(gt, trajectories[name], lengths, step, align, scored, snippet_length)}
        for name, (role, gt, scored) in ground_truth.items()
    }
    return {"motion": motion, "sequences": sequences, "averages": averages(sequences)}, None, trajectories
