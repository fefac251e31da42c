"""Visual-odometry metrics: KITTI devkit t_rel / r_rel, ATE, and SfMLearner's 5-frame snippet ATE.

The KITTI odometry devkit's evaluation (Geiger et al., CVPR 2012; the devkit's evaluate_odometry.cpp).
Everything is computed in float64 numpy; inputs may be numpy or torch.
Poses are camera-to-world, (N, 3, 4) or (N, 4, 4).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

ArrayLike = np.ndarray | torch.Tensor

KITTI_SEGMENT_LENGTHS: tuple[int, ...] = (100, 200, 300, 400, 500, 600, 700, 800)
ALIGNMENTS: tuple[str, ...] = ("none", "scale", "se3", "sim3")


def _as_float64_array(values: ArrayLike, name: str) -> np.ndarray:
    if isinstance(values, torch.Tensor):
        return values.detach().cpu().to(torch.float64).numpy()
    if isinstance(values, np.ndarray):
        return values.astype(np.float64, copy=False)
    raise TypeError(f"{name} must be a numpy array or a torch tensor, got {type(values).__name__}")


def _as_homogeneous_poses(poses: ArrayLike, name: str) -> np.ndarray:
    """(N, 3, 4) or (N, 4, 4) camera-to-world poses as finite (N, 4, 4) float64."""
    array = _as_float64_array(poses, name)
    if array.ndim != 3 or array.shape[1:] not in ((3, 4), (4, 4)):
        raise ValueError(f"{name} must have shape (N, 3, 4) or (N, 4, 4), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains {int((~np.isfinite(array)).sum())} non-finite values")
    determinants = np.linalg.det(array[:, :3, :3])
    if not (determinants > 0).all():
        bad = int(np.argmax(determinants <= 0))
        raise ValueError(
            f"{name}[{bad}] has a rotation block with determinant {determinants[bad]:g}; expected a rotation (+1)"
        )
    if array.shape[1] == 4:
        if not np.allclose(array[:, 3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError(f"{name} is (N, 4, 4) but its last rows are not [0, 0, 0, 1]")
        return array
    homogeneous = np.zeros((array.shape[0], 4, 4))
    homogeneous[:, :3] = array
    homogeneous[:, 3, 3] = 1.0
    return homogeneous


def relative_to_first(poses: ArrayLike) -> np.ndarray:
    """(N, 3, 4) / (N, 4, 4) camera-to-world poses re-expressed in the first camera's frame, as (N, 4, 4)."""
    homogeneous = _as_homogeneous_poses(poses, "poses")
    return np.linalg.inv(homogeneous[0]) @ homogeneous


def _rotation_angle(rotations: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (...,) rotation angle in radians, arccos((trace - 1) / 2) as the devkit does."""
    trace = np.trace(rotations, axis1=-2, axis2=-1)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def kitti_odometry_errors(
    gt_poses: ArrayLike,
    pred_poses: ArrayLike,
    lengths: Sequence[float] = KITTI_SEGMENT_LENGTHS,
    step: int = 10,
) -> dict:
    """Relative translation / rotation errors of the official KITTI odometry devkit.

    For every `step`-th frame `first` and every length L: `last` = first frame with
    dist[last] > dist[first] + L along the GT path (skipped if none);
    E = inv(inv(P_first) P_last) @ inv(G_first) G_last; errors ||t_E|| / L and angle(R_E) / L.
    Note that `last` overshoots L by up to one frame step, so the GT segment is slightly longer than L while
    the devkit still divides by L.

    Args:
        gt_poses: (N, 3, 4) or (N, 4, 4) ground-truth camera-to-world poses, metres.
        pred_poses: same shape, predicted poses (metric scale; scale-align beforehand if monocular).
        lengths: segment lengths in metres.
        step: stride in frames between segment starts (10 = one second at KITTI's 10 Hz).

    Returns:
        dict with `t_rel` (percent), `r_rel` (degrees per 100 m), `num_segments` (int), and `per_length`:
        {L: {"t_rel", "r_rel", "num_segments"}} for the lengths that had at least one segment.

    Raises:
        ValueError: different numbers of poses, bad shapes, non-finite values, bad lengths/step, or a GT path
            no longer than the shortest segment length (no segment at all).
    """
    gt = _as_homogeneous_poses(gt_poses, "gt_poses")
    pred = _as_homogeneous_poses(pred_poses, "pred_poses")
    if gt.shape[0] != pred.shape[0]:
        raise ValueError(f"gt_poses has {gt.shape[0]} poses but pred_poses has {pred.shape[0]}")
    lengths_array = np.asarray(list(lengths), dtype=np.float64)
    if lengths_array.ndim != 1 or lengths_array.size == 0 or not (lengths_array > 0).all():
        raise ValueError(f"lengths must be a non-empty sequence of positive numbers, got {list(lengths)}")
    if int(step) != step or step < 1:
        raise ValueError(f"step must be a positive integer, got {step}")
    # A generic inverse, as the devkit uses: poses read from text files are only nearly orthonormal.
    gt = np.linalg.inv(gt[0]) @ gt
    pred = np.linalg.inv(pred[0]) @ pred

    step_lengths = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    dist = np.concatenate([[0.0], np.cumsum(step_lengths)])
    shortest = float(lengths_array.min())
    if dist[-1] <= shortest:
        raise ValueError(
            f"the ground-truth path is {dist[-1]:.3f} m long, not longer than the shortest segment length "
            f"{shortest:g} m: no segment can be evaluated"
        )

    firsts = np.arange(0, gt.shape[0], int(step))
    # dist is non-decreasing, so side="right" gives the first index with dist > dist[first] + L.
    lasts = np.searchsorted(dist, dist[firsts][:, None] + lengths_array[None, :], side="right")
    first_index, length_index = np.nonzero(lasts < gt.shape[0])
    first_frames = firsts[first_index]
    last_frames = lasts[first_index, length_index]
    segment_lengths = lengths_array[length_index]

    gt_delta = np.linalg.inv(gt[first_frames]) @ gt[last_frames]
    pred_delta = np.linalg.inv(pred[first_frames]) @ pred[last_frames]
    error = np.linalg.inv(pred_delta) @ gt_delta
    t_err = np.linalg.norm(error[:, :3, 3], axis=1) / segment_lengths
    r_err = _rotation_angle(error[:, :3, :3]) / segment_lengths

    per_length = {}
    for index, length in enumerate(lengths_array):
        selected = length_index == index
        if selected.any():
            key = int(length) if float(length).is_integer() else float(length)
            per_length[key] = {
                "t_rel": float(100.0 * t_err[selected].mean()),
                "r_rel": float(np.degrees(r_err[selected].mean()) * 100.0),
                "num_segments": int(selected.sum()),
            }
    return {
        "t_rel": float(100.0 * t_err.mean()),
        "r_rel": float(np.degrees(r_err.mean()) * 100.0),
        "num_segments": int(t_err.size),
        "per_length": per_length,
    }


def _as_positions(trajectory: ArrayLike, name: str) -> np.ndarray:
    """(N, 3) positions, or the translations of (N, 3, 4) / (N, 4, 4) poses, as finite (N, 3) float64."""
    array = _as_float64_array(trajectory, name)
    if array.ndim == 3:
        return _as_homogeneous_poses(array, name)[:, :3, 3]
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), (N, 3, 4) or (N, 4, 4), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains {int((~np.isfinite(array)).sum())} non-finite values")
    return array


def umeyama_alignment(
    source: ArrayLike, target: ArrayLike, with_scale: bool = True
) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares similarity (or rigid) transform mapping `source` points onto `target` (Umeyama 1991).

    Args:
        source: (N, 3) points, e.g. predicted positions.
        target: (N, 3) points, e.g. ground-truth positions.
        with_scale: estimate the scale (Sim(3)); otherwise scale = 1 (SE(3)).

    Returns:
        (scale, rotation (3, 3), translation (3,)) with target ≈ scale * rotation @ source + translation.
    """
    src = _as_positions(source, "source")
    dst = _as_positions(target, "target")
    if src.shape != dst.shape:
        raise ValueError(f"source and target must have the same shape, got {src.shape} and {dst.shape}")
    if src.shape[0] < 2:
        raise ValueError(f"alignment needs at least 2 points, got {src.shape[0]}")
    src_mean, dst_mean = src.mean(axis=0), dst.mean(axis=0)
    src_centred, dst_centred = src - src_mean, dst - dst_mean
    covariance = dst_centred.T @ src_centred / src.shape[0]
    u, singular_values, vt = np.linalg.svd(covariance)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    if with_scale:
        src_variance = (src_centred**2).sum(axis=1).mean()
        if src_variance == 0:
            raise ValueError("source points are all identical: the scale of a Sim(3) alignment is undefined")
        scale = float(np.trace(np.diag(singular_values) @ sign) / src_variance)
    else:
        scale = 1.0
    translation = dst_mean - scale * rotation @ src_mean
    return scale, rotation, translation


def absolute_trajectory_error(gt_trajectory: ArrayLike, pred_trajectory: ArrayLike, alignment: str = "none") -> dict:
    """Absolute trajectory error: statistics of position errors after aligning the prediction to the GT.

    Both trajectories must be in a common frame for `alignment="none"` / `"scale"` (e.g. both from
    `relative_to_first`).

    Args:
        gt_trajectory: (N, 3) positions or (N, 3, 4) / (N, 4, 4) camera-to-world poses, metres.
        pred_trajectory: same, predicted.
        alignment: "none"; "scale" (least-squares scale s = <gt, pred> / <pred, pred> about the origin, no
            rotation or translation); "se3" / "sim3" (Umeyama, without / with scale).

    Returns:
        dict of floats: `rmse`, `mean`, `median`, `max` of the per-frame position error (metres), and
        `scale`, the scale applied to the prediction (1 for "none" and "se3").
    """
    if alignment not in ALIGNMENTS:
        raise ValueError(f"unknown alignment {alignment!r}; choose one of {list(ALIGNMENTS)}")
    gt = _as_positions(gt_trajectory, "gt_trajectory")
    pred = _as_positions(pred_trajectory, "pred_trajectory")
    if gt.shape != pred.shape:
        raise ValueError(f"gt_trajectory and pred_trajectory differ: {gt.shape[0]} and {pred.shape[0]} positions")
    scale = 1.0
    if alignment == "scale":
        pred_norm = float((pred**2).sum())
        if pred_norm == 0:
            raise ValueError("pred_trajectory is all zeros: the least-squares scale is undefined")
        scale = float((gt * pred).sum() / pred_norm)
        aligned = scale * pred
    elif alignment in ("se3", "sim3"):
        scale, rotation, translation = umeyama_alignment(pred, gt, with_scale=alignment == "sim3")
        aligned = scale * pred @ rotation.T + translation
    else:
        aligned = pred
    errors = np.linalg.norm(aligned - gt, axis=1)
    return {
        "rmse": float(np.sqrt((errors**2).mean())),
        "mean": float(errors.mean()),
        "median": float(np.median(errors)),
        "max": float(errors.max()),
        "scale": scale,
    }


def _snippet_positions(snippets: np.ndarray, name: str) -> np.ndarray:
    """(S, K, 3) positions, or (S, K, 3|4, 4) poses re-expressed relative to each snippet's first pose."""
    if snippets.ndim == 3 and snippets.shape[2] == 3:
        if not np.isfinite(snippets).all():
            raise ValueError(f"{name} contains non-finite values")
        return snippets
    if snippets.ndim == 4:
        count, length = snippets.shape[:2]
        poses = _as_homogeneous_poses(snippets.reshape(count * length, *snippets.shape[2:]), name)
        poses = poses.reshape(count, length, 4, 4)
        return (np.linalg.inv(poses[:, :1]) @ poses)[:, :, :3, 3]
    raise ValueError(f"{name} must have shape (S, K, 3), (S, K, 3, 4) or (S, K, 4, 4), got {snippets.shape}")


def snippet_ate(gt_snippets: ArrayLike, pred_snippets: ArrayLike) -> dict:
    """SfMLearner's snippet ATE (Zhou et al. 2017): per snippet, match the first positions, fit one scale.

    Per snippet of K frames (K = 5 in the protocol): pred += gt[0] - pred[0];
    s = <gt, pred> / <pred, pred>; error = sqrt(sum ||s * pred - gt||^2) / K. That last division is the
    reference code's (it is not an RMSE, which would divide by sqrt(K) inside); kept so numbers compare.
    Poses are first re-expressed relative to the snippet's first pose (as the reference's snippet files are).
    A predicted snippet that does not move (all positions equal) has no defined scale, but every scale gives
    the same error, sqrt(sum ||gt||^2) / K: that is its error (the reference code divides by zero there), so
    a stationary stretch of a prediction cannot abort a whole evaluation.

    Args:
        gt_snippets: (S, K, 3) positions or (S, K, 3, 4) / (S, K, 4, 4) camera-to-world poses.
        pred_snippets: same shape, predicted.

    Returns:
        dict of floats `mean`, `std` (population) over snippets and `num_snippets`.
    """
    gt = _snippet_positions(_as_float64_array(gt_snippets, "gt_snippets"), "gt_snippets")
    pred = _snippet_positions(_as_float64_array(pred_snippets, "pred_snippets"), "pred_snippets")
    if gt.shape != pred.shape:
        raise ValueError(f"gt_snippets and pred_snippets must have the same shape, got {gt.shape} and {pred.shape}")
    if gt.shape[0] == 0 or gt.shape[1] < 2:
        raise ValueError(f"need at least one snippet of at least 2 frames, got shape {gt.shape}")
    pred = pred + (gt[:, :1] - pred[:, :1])
    pred_norm = (pred**2).sum(axis=(1, 2))
    # pred == 0 everywhere where pred_norm == 0, so any scale scores the same there; 0 avoids 0 / 0.
    moving = pred_norm > 0
    scale = np.zeros_like(pred_norm)
    scale[moving] = (gt * pred).sum(axis=(1, 2))[moving] / pred_norm[moving]
    errors = np.sqrt(((scale[:, None, None] * pred - gt) ** 2).sum(axis=(1, 2))) / gt.shape[1]
    return {"mean": float(errors.mean()), "std": float(errors.std()), "num_snippets": int(errors.size)}


def trajectory_snippets(poses: ArrayLike, snippet_length: int) -> np.ndarray:
    """Every window of ``snippet_length`` consecutive poses of a trajectory, stride 1.

    Args:
        poses: (N, 3, 4) or (N, 4, 4) camera-to-world poses.
        snippet_length: K >= 2 frames per window.

    Returns:
        (N - K + 1, K, 4, 4) float64; window ``i`` holds poses ``i .. i + K - 1``.
    """
    if int(snippet_length) != snippet_length or snippet_length < 2:
        raise ValueError(f"snippet_length must be an integer >= 2, got {snippet_length}")
    array = _as_homogeneous_poses(poses, "poses")
    if array.shape[0] < snippet_length:
        raise ValueError(f"a trajectory of {array.shape[0]} poses has no snippet of {snippet_length} frames")
    windows = np.lib.stride_tricks.sliding_window_view(array, int(snippet_length), axis=0)
    return np.ascontiguousarray(windows.transpose(0, 3, 1, 2))  # (S, 4, 4, K) -> (S, K, 4, 4)


def trajectory_snippet_ate(gt_poses: ArrayLike, pred_poses: ArrayLike, snippet_length: int = 5) -> dict:
    """:func:`snippet_ate` over every window of ``snippet_length`` frames of two whole trajectories.

    SfMLearner (Zhou et al., CVPR 2017) scores one snippet per target frame of a test sequence, the frames
    around it; a net that predicts only frame-to-frame motion is scored on its chained trajectory cut into the
    same windows, as monodepth2 does (Godard et al., ICCV 2019). Each window is re-expressed relative to its
    own first pose, so a drift accumulated before the window does not count.

    Args:
        gt_poses: (N, 3, 4) or (N, 4, 4) ground-truth camera-to-world poses, metres.
        pred_poses: same shape, predicted.
        snippet_length: K, frames per window (5 in the protocol).

    Returns:
        dict of `mean`, `std` (population, metres) over the ``N - K + 1`` windows, `num_snippets` and
        `snippet_length`.
    """
    gt = trajectory_snippets(gt_poses, snippet_length)
    pred = trajectory_snippets(pred_poses, snippet_length)
    if gt.shape != pred.shape:
        raise ValueError(
            f"gt_poses has {gt.shape[0] + snippet_length - 1} poses but pred_poses has "
            f"{pred.shape[0] + snippet_length - 1}"
        )
    return {**snippet_ate(gt, pred), "snippet_length": int(snippet_length)}
