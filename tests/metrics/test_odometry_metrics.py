"""Tests of superdepth.metrics.odometry: KITTI devkit errors, ATE with alignments, snippet ATE."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from superdepth.metrics.odometry import (
    KITTI_SEGMENT_LENGTHS,
    absolute_trajectory_error,
    kitti_odometry_errors,
    relative_to_first,
    snippet_ate,
    trajectory_snippet_ate,
    trajectory_snippets,
    umeyama_alignment,
)


def _rotation_y(angle: float) -> np.ndarray:
    """Rotation about the camera's vertical axis (y points down in KITTI camera frames): a yaw."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * skew + (1 - math.cos(angle)) * skew @ skew


def _poses(rotations: np.ndarray, positions: np.ndarray) -> np.ndarray:
    poses = np.zeros((len(positions), 3, 4))
    poses[:, :, :3] = rotations
    poses[:, :, 3] = positions
    return poses


def _straight_line(num_frames: int, step_m: float = 1.0) -> np.ndarray:
    """(N, 3, 4) camera-to-world poses driving forward (+z) at `step_m` metres per frame."""
    positions = np.zeros((num_frames, 3))
    positions[:, 2] = step_m * np.arange(num_frames)
    return _poses(np.broadcast_to(np.eye(3), (num_frames, 3, 3)), positions)


def _curvy_drive(num_frames: int) -> np.ndarray:
    """(N, 3, 4) poses of a car turning gently left and right at about 1 m per frame."""
    yaw = 0.3 * np.sin(np.arange(num_frames) / 60.0)
    rotations = np.stack([_rotation_y(a) for a in yaw])
    forward = rotations[:, :, 2]
    positions = np.concatenate([np.zeros((1, 3)), np.cumsum(forward[:-1], axis=0)])
    positions[:, 1] = 0.2 * np.sin(np.arange(num_frames) / 25.0)  # small bumps
    return _poses(rotations, positions)


def _segment_counts(num_frames: int, step: int = 10) -> dict[int, int]:
    """On a 1 m/frame line dist[i] = i, so a segment of length L from `first` ends at first + L + 1."""
    return {length: len(range(0, num_frames - length - 1, step)) for length in KITTI_SEGMENT_LENGTHS}


def _devkit_loop(gt: np.ndarray, pred: np.ndarray, lengths, step):
    """Literal port of evaluate_odometry.cpp (calcSequenceErrors), for comparison; (N, 4, 4) inputs."""
    dist = [0.0]
    for i in range(1, len(gt)):
        dist.append(dist[-1] + float(np.linalg.norm(gt[i, :3, 3] - gt[i - 1, :3, 3])))
    t_errors, r_errors = [], []
    for first in range(0, len(gt), step):
        for length in lengths:
            last = next((i for i in range(first, len(dist)) if dist[i] > dist[first] + length), -1)
            if last == -1:
                continue
            delta_gt = np.linalg.inv(gt[first]) @ gt[last]
            delta_pred = np.linalg.inv(pred[first]) @ pred[last]
            error = np.linalg.inv(delta_pred) @ delta_gt
            d = 0.5 * (np.trace(error[:3, :3]) - 1.0)
            r_errors.append(math.acos(max(min(d, 1.0), -1.0)) / length)
            t_errors.append(float(np.linalg.norm(error[:3, 3])) / length)
    return 100 * np.mean(t_errors), np.degrees(np.mean(r_errors)) * 100, len(t_errors)


def _to_homogeneous(poses: np.ndarray) -> np.ndarray:
    out = np.tile(np.eye(4), (len(poses), 1, 1))
    out[:, :3] = poses
    return out


# ---------------------------------------------------------------- kitti_odometry_errors


def test_perfect_estimate_has_zero_error_even_in_another_world_frame():
    gt = _curvy_drive(950)
    other_world = np.eye(4)
    other_world[:3, :3] = _rotation(np.array([0.3, 1.0, -0.2]), 0.7)
    other_world[:3, 3] = [5.0, -2.0, 30.0]
    pred = (other_world @ _to_homogeneous(gt))[:, :3]
    errors = kitti_odometry_errors(gt, pred)
    assert errors["t_rel"] == pytest.approx(0.0, abs=1e-9)
    assert errors["r_rel"] == pytest.approx(0.0, abs=1e-5)  # arccos near 1 loses digits: ~1e-8 rad
    assert errors["num_segments"] > 0


def test_constant_translation_drift_gives_analytic_t_rel():
    drift = 0.02
    num_frames = 1000
    gt = _straight_line(num_frames)
    pred = _straight_line(num_frames, step_m=1.0 + drift)
    errors = kitti_odometry_errors(gt, pred)
    counts = _segment_counts(num_frames)
    # The segment ends at the first frame strictly beyond L, i.e. L + 1 metres of GT, divided by L.
    for length in KITTI_SEGMENT_LENGTHS:
        assert errors["per_length"][length]["num_segments"] == counts[length]
        assert errors["per_length"][length]["t_rel"] == pytest.approx(100 * drift * (length + 1) / length)
        assert errors["per_length"][length]["r_rel"] == 0.0
    weighted = sum(counts[L] * (L + 1) / L for L in counts) / sum(counts.values())
    assert errors["t_rel"] == pytest.approx(100 * drift * weighted)
    assert errors["t_rel"] == pytest.approx(100 * drift, rel=0.01)  # the 1-frame overshoot is < 1 %
    assert errors["r_rel"] == 0.0
    assert errors["num_segments"] == sum(counts.values())


def test_constant_yaw_drift_gives_analytic_r_rel():
    yaw_per_metre = 1e-3
    num_frames = 1000
    gt = _straight_line(num_frames)
    yaw = yaw_per_metre * np.arange(num_frames)  # 1 m per frame
    pred = _poses(np.stack([_rotation_y(a) for a in yaw]), gt[:, :, 3])
    errors = kitti_odometry_errors(gt, pred)
    counts = _segment_counts(num_frames)
    for length in KITTI_SEGMENT_LENGTHS:
        # Rotation error of a segment spanning L + 1 frames is (L + 1) * w; divided by L.
        expected = math.degrees(yaw_per_metre * (length + 1) / length) * 100
        assert errors["per_length"][length]["r_rel"] == pytest.approx(expected, rel=1e-6)
    weighted = sum(counts[L] * (L + 1) / L for L in counts) / sum(counts.values())
    assert errors["r_rel"] == pytest.approx(math.degrees(yaw_per_metre) * 100 * weighted, rel=1e-6)


def test_matches_literal_devkit_loop_on_irregular_motion():
    rng = np.random.default_rng(3)
    gt = _curvy_drive(260)
    gt[:, :, 3] *= rng.uniform(0.5, 1.5, size=(260, 1))  # irregular speed
    pred = gt.copy()
    pred[:, :, 3] += np.cumsum(rng.normal(0, 0.05, size=(260, 3)), axis=0)
    pred[:, :, :3] = np.stack([r @ _rotation(rng.normal(size=3), 0.01 * i**0.5) for i, r in enumerate(gt[:, :, :3])])
    lengths, step = (20.0, 35.5, 60.0), 3
    errors = kitti_odometry_errors(gt, pred, lengths=lengths, step=step)
    t_rel, r_rel, count = _devkit_loop(_to_homogeneous(gt), _to_homogeneous(pred), lengths, step)
    assert errors["t_rel"] == pytest.approx(t_rel, rel=1e-9)
    assert errors["r_rel"] == pytest.approx(r_rel, rel=1e-9)
    assert errors["num_segments"] == count
    assert set(errors["per_length"]) == {20, 35.5, 60}


def test_torch_and_homogeneous_inputs_agree_with_numpy():
    gt = _curvy_drive(300)
    pred = gt.copy()
    pred[:, :, 3] *= 1.03
    reference = kitti_odometry_errors(gt, pred, lengths=(50, 100))
    from_torch = kitti_odometry_errors(torch.tensor(gt), torch.tensor(_to_homogeneous(pred)), lengths=(50, 100))
    assert from_torch["t_rel"] == pytest.approx(reference["t_rel"], rel=1e-12)
    assert from_torch["r_rel"] == pytest.approx(reference["r_rel"], rel=1e-9, abs=1e-9)


def test_too_short_trajectory_raises_with_path_length():
    with pytest.raises(ValueError, match=r"49\.000 m long.*shortest segment length 100 m"):
        kitti_odometry_errors(_straight_line(50), _straight_line(50))


_BAD_LAST_ROW = np.tile(np.eye(4), (10, 1, 1))
_BAD_LAST_ROW[4, 3, 0] = 1.0


@pytest.mark.parametrize(
    "gt, pred, message",
    [
        (_straight_line(10), _straight_line(11), "10 poses but pred_poses has 11"),
        (np.zeros((10, 3, 3)), np.zeros((10, 3, 3)), r"gt_poses must have shape \(N, 3, 4\) or \(N, 4, 4\)"),
        (_BAD_LAST_ROW, _BAD_LAST_ROW, r"gt_poses is \(N, 4, 4\) but its last rows are not \[0, 0, 0, 1\]"),
        (_straight_line(10), np.zeros((10, 3, 4)), r"pred_poses\[0\] has a rotation block with determinant 0"),
    ],
)
def test_bad_pose_arrays_raise(gt, pred, message):
    with pytest.raises(ValueError, match=message):
        kitti_odometry_errors(gt, pred)


def test_non_finite_poses_raise():
    pred = _straight_line(20)
    pred[5, 0, 3] = np.nan
    with pytest.raises(ValueError, match="pred_poses contains 1 non-finite"):
        kitti_odometry_errors(_straight_line(20), pred, lengths=(5,))


# ---------------------------------------------------------------- ATE


def _similar_copy(positions: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rotation = _rotation(np.array([1.0, 2.0, 0.5]), 0.9)
    translation = np.array([3.0, -1.0, 7.0])
    return scale * positions @ rotation.T + translation, rotation, translation


def test_sim3_alignment_removes_scale_rotation_translation():
    gt = _curvy_drive(200)
    pred_positions, _, _ = _similar_copy(gt[:, :, 3], scale=0.37)
    aligned = absolute_trajectory_error(gt, pred_positions, alignment="sim3")
    assert aligned["rmse"] == pytest.approx(0.0, abs=1e-9)
    assert aligned["scale"] == pytest.approx(1 / 0.37)
    assert absolute_trajectory_error(gt, pred_positions, alignment="none")["rmse"] > 1.0
    assert absolute_trajectory_error(gt, pred_positions, alignment="se3")["rmse"] > 1.0  # scale left over


def test_se3_alignment_removes_rigid_motion():
    gt = _curvy_drive(200)[:, :, 3]
    pred, _, _ = _similar_copy(gt, scale=1.0)
    result = absolute_trajectory_error(gt, pred, alignment="se3")
    assert result["rmse"] == pytest.approx(0.0, abs=1e-9) and result["scale"] == 1.0


def test_umeyama_recovers_the_transform():
    source = _curvy_drive(100)[:, :, 3]
    target, rotation, translation = _similar_copy(source, scale=2.5)
    scale, rotation_est, translation_est = umeyama_alignment(source, target)
    assert scale == pytest.approx(2.5)
    assert np.allclose(rotation_est, rotation) and np.allclose(translation_est, translation)
    assert np.linalg.det(rotation_est) == pytest.approx(1.0)


def test_scale_alignment_and_hand_computed_errors():
    gt = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1.0, 0.0]])
    scaled = absolute_trajectory_error(gt, gt / 4, alignment="scale")
    assert scaled["scale"] == pytest.approx(4.0) and scaled["rmse"] == pytest.approx(0.0)
    # Per-frame errors 0, 1, 2: rmse sqrt(5/3), mean 1, median 1, max 2.
    pred = gt + np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]])
    result = absolute_trajectory_error(gt, pred)
    assert result == pytest.approx({"rmse": math.sqrt(5 / 3), "mean": 1.0, "median": 1.0, "max": 2.0, "scale": 1.0})


def test_ate_bad_inputs_raise():
    with pytest.raises(ValueError, match=r"unknown alignment 'affine'.*'sim3'"):
        absolute_trajectory_error(np.zeros((3, 3)), np.zeros((3, 3)), alignment="affine")
    with pytest.raises(ValueError, match="3 and 4 positions"):
        absolute_trajectory_error(np.zeros((3, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"gt_trajectory must have shape \(N, 3\)"):
        absolute_trajectory_error(np.zeros((3, 2)), np.zeros((3, 2)))


# ---------------------------------------------------------------- snippet ATE and helpers


def test_snippet_ate_hand_computed_and_scale_invariant():
    # Prediction orthogonal to the GT: the fitted scale is 0, error sqrt(1^2) / 2 frames = 0.5.
    gt = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    pred = np.array([[[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    assert snippet_ate(gt, pred) == pytest.approx({"mean": 0.5, "std": 0.0, "num_snippets": 1})
    poses = _curvy_drive(25)
    gt_snippets = np.stack([poses[i : i + 5] for i in range(0, 20, 4)])
    pred_snippets = gt_snippets.copy()
    pred_snippets[..., 3] *= np.array([0.1, 0.5, 2.0, 3.0, 7.0])[:, None, None]  # a scale per snippet
    result = snippet_ate(gt_snippets, pred_snippets)
    assert result["mean"] == pytest.approx(0.0, abs=1e-12) and result["num_snippets"] == 5


def test_a_stationary_predicted_snippet_scores_the_length_of_the_true_one():
    # No scale is defined for a prediction that does not move, but every scale gives sqrt(sum ||gt||^2) / K.
    gt = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 2.0]], [[0.0, 0.0, 0.0], [3.0, 0.0, 4.0], [0, 0, 0]]])
    pred = np.zeros_like(gt)
    pred[1] += 7.0  # a constant offset: still stationary once the first positions are matched
    result = snippet_ate(gt, pred)
    assert result["num_snippets"] == 2
    assert result["mean"] == pytest.approx((math.sqrt(5.0) / 3 + 5.0 / 3) / 2, rel=1e-12)


def test_the_windows_of_a_trajectory_are_its_consecutive_poses():
    poses = _curvy_drive(9)
    windows = trajectory_snippets(poses, 5)
    assert windows.shape == (5, 5, 4, 4)
    for i in range(5):
        np.testing.assert_array_equal(windows[i], _to_homogeneous(poses)[i : i + 5])
    with pytest.raises(ValueError, match="9 poses has no snippet of 10 frames"):
        trajectory_snippets(poses, 10)
    with pytest.raises(ValueError, match="integer >= 2, got 1"):
        trajectory_snippets(poses, 1)


def test_a_lateral_drift_scores_its_analytic_snippet_ate():
    # Straight ahead at 1 m / frame; the prediction also slides a metres sideways per frame. Every window,
    # relative to its first pose, is gt_k = (0, 0, k), pred_k = (a k, 0, k), k = 0..4: the fitted scale is
    # 1 / (1 + a^2) and the error sqrt(sum_k k^2 a^2 / (1 + a^2)) / 5 = sqrt(30 a^2 / (1 + a^2)) / 5.
    a, frames = 0.1, 40
    gt = _straight_line(frames)
    pred = gt.copy()
    pred[:, 0, 3] = a * np.arange(frames)
    result = trajectory_snippet_ate(gt, pred, 5)
    expected = math.sqrt(30 * a**2 / (1 + a**2)) / 5
    assert result == pytest.approx({"mean": expected, "std": 0.0, "num_snippets": 36, "snippet_length": 5})


def test_the_snippet_ate_forgets_the_drift_accumulated_before_each_window():
    # A prediction whose every step turns 0.02 rad more than the truth ends far off (large whole-trajectory
    # ATE), but each window holds only four wrong steps and is scored from its own first pose: a few cm.
    gt, frames = _curvy_drive(200), 200
    pred = [np.eye(4)]
    homogeneous = _to_homogeneous(gt)
    for i in range(frames - 1):
        step = np.linalg.inv(homogeneous[i]) @ homogeneous[i + 1]
        step[:3, :3] = step[:3, :3] @ _rotation_y(0.02)
        pred.append(pred[-1] @ step)
    pred = np.stack(pred)
    whole = trajectory_snippet_ate(gt, pred, 5)
    assert absolute_trajectory_error(gt, pred)["rmse"] > 10.0
    assert 0 < whole["mean"] < 0.05 and whole["num_snippets"] == frames - 4
    # Moving the whole prediction rigidly changes no window.
    moved = _to_homogeneous(_poses(_rotation_y(1.0), np.array([[5.0, -1.0, 30.0]])))[0] @ pred
    assert trajectory_snippet_ate(gt, moved, 5) == pytest.approx(whole, rel=1e-9)


def test_relative_to_first_starts_at_identity():
    poses = _curvy_drive(30)
    poses[:, :, 3] += [10.0, 0.0, -4.0]
    relative = relative_to_first(poses)
    assert np.allclose(relative[0], np.eye(4))
    homogeneous = _to_homogeneous(poses)
    assert np.allclose(np.linalg.inv(relative[3]) @ relative[9], np.linalg.inv(homogeneous[3]) @ homogeneous[9])
