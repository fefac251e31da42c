"""Log-quaternion rotations and SE(3) helpers: known answers, round trips, edge angles, kornia agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from kornia.geometry import conversions

from superdepth.geometry.pose import (
    chain_relative_poses,
    compose_poses,
    invert_pose,
    log_quaternion_to_matrix,
    log_quaternion_to_quaternion,
    matrix_to_log_quaternion,
    pose_vec_to_matrix,
    quaternion_to_log_quaternion,
    relative_poses,
)

EDGE_ANGLES = [0.0, 1e-8, 1e-4, 1.0, math.pi - 1e-6, math.pi]  # full rotation angles, radians


def _random_axes(count: int) -> torch.Tensor:
    axes = torch.randn(count, 3, dtype=torch.float64)
    return axes / axes.norm(dim=-1, keepdim=True)


def _random_log_quaternions(count: int, max_half_angle: float = math.pi / 2 - 1e-3) -> torch.Tensor:
    return _random_axes(count) * torch.rand(count, 1, dtype=torch.float64) * max_half_angle


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about unit ``axis``, written out independently of the code under test."""
    hat = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * hat + (1.0 - math.cos(angle)) * hat @ hat


def _random_poses(count: int) -> torch.Tensor:
    return pose_vec_to_matrix(torch.randn(count, 3, dtype=torch.float64), _random_log_quaternions(count))


# ------------------------------------------------------------------------------------------------------ rotations


def test_log_quaternion_is_half_the_rotation_angle() -> None:
    for axis, angle in zip(_random_axes(8).numpy(), np.linspace(0.1, 3.0, 8)):
        v = torch.from_numpy(axis * angle / 2.0)
        np.testing.assert_allclose(log_quaternion_to_matrix(v).numpy(), _rodrigues(axis, angle), atol=1e-12)
    # +90 degrees about z maps x to y (right-handed, acting on column vectors).
    R = log_quaternion_to_matrix(torch.tensor([0.0, 0.0, math.pi / 4], dtype=torch.float64))
    x_axis, y_axis = torch.eye(3, dtype=torch.float64)[:2]
    torch.testing.assert_close(R @ x_axis, y_axis, atol=1e-12, rtol=0)


def test_log_quaternion_to_quaternion_formula_and_round_trip() -> None:
    v = _random_log_quaternions(64)
    q = log_quaternion_to_quaternion(v)
    norm = v.norm(dim=-1, keepdim=True)
    torch.testing.assert_close(q, torch.cat([torch.cos(norm), torch.sin(norm) * v / norm], dim=-1))
    torch.testing.assert_close(q.norm(dim=-1), torch.ones(64, dtype=torch.float64))
    torch.testing.assert_close(quaternion_to_log_quaternion(q), v)


def test_quaternion_to_log_picks_the_non_negative_hemisphere_and_normalises() -> None:
    q = log_quaternion_to_quaternion(_random_log_quaternions(32))
    v = quaternion_to_log_quaternion(q)
    torch.testing.assert_close(quaternion_to_log_quaternion(-q), v)
    torch.testing.assert_close(quaternion_to_log_quaternion(3.0 * q), v)
    # |v| > pi/2 lands on w < 0; its log comes back as the same rotation with |v| <= pi/2.
    long_v = _random_axes(16) * 2.5
    folded = quaternion_to_log_quaternion(log_quaternion_to_quaternion(long_v))
    assert torch.all(folded.norm(dim=-1) <= math.pi / 2 + 1e-12)
    torch.testing.assert_close(log_quaternion_to_matrix(folded), log_quaternion_to_matrix(long_v))


def test_rotations_are_proper() -> None:
    R = log_quaternion_to_matrix(_random_axes(100) * torch.rand(100, 1, dtype=torch.float64) * 4.0)
    identity = torch.eye(3, dtype=torch.float64).expand(100, 3, 3)
    torch.testing.assert_close(R.transpose(-1, -2) @ R, identity, atol=1e-12, rtol=0)
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(100, dtype=torch.float64))


def test_matrix_log_round_trip_on_random_rotations() -> None:
    v = _random_log_quaternions(200)
    torch.testing.assert_close(matrix_to_log_quaternion(log_quaternion_to_matrix(v)), v, atol=1e-12, rtol=0)
    v_batched = v.reshape(10, 20, 3)
    assert log_quaternion_to_matrix(v_batched).shape == (10, 20, 3, 3)
    assert matrix_to_log_quaternion(log_quaternion_to_matrix(v_batched)).shape == (10, 20, 3)


@pytest.mark.parametrize("angle", EDGE_ANGLES)
def test_matrix_log_round_trip_at_edge_angles(angle: float) -> None:
    axes = _random_axes(16)
    # Built independently (Rodrigues), so the exact-pi matrices are exact half turns, not a quaternion's rounding.
    R = torch.from_numpy(np.stack([_rodrigues(a, angle) for a in axes.numpy()]))
    v = matrix_to_log_quaternion(R)
    assert torch.all(torch.isfinite(v))
    assert torch.all(v.norm(dim=-1) <= math.pi / 2 + 1e-12)
    torch.testing.assert_close(v.norm(dim=-1), torch.full((16,), angle / 2, dtype=torch.float64), atol=1e-9, rtol=0)
    torch.testing.assert_close(log_quaternion_to_matrix(v), R, atol=1e-12, rtol=0)
    if angle < 3.0:  # away from the half turn the sign of v is unique
        torch.testing.assert_close(v, axes * angle / 2, atol=1e-15, rtol=1e-9)
    else:  # at and next to pi, +v and -v are (nearly) the same rotation: the axis up to sign
        alignment = (v / v.norm(dim=-1, keepdim=True) * axes).sum(dim=-1).abs()
        torch.testing.assert_close(alignment, torch.ones(16, dtype=torch.float64), atol=1e-9, rtol=0)


@pytest.mark.parametrize("angle", EDGE_ANGLES)
def test_float32_edge_angles_stay_rotations(angle: float) -> None:
    axes = _random_axes(16).float()
    R = log_quaternion_to_matrix(axes * angle / 2)
    torch.testing.assert_close(log_quaternion_to_matrix(matrix_to_log_quaternion(R)), R, atol=1e-5, rtol=0)


def test_agreement_with_kornia_axis_angle_conversions() -> None:
    # kornia's axis-angle functions are a separate code path from the quaternion ones we build on.
    v = _random_log_quaternions(100)
    torch.testing.assert_close(log_quaternion_to_matrix(v), conversions.axis_angle_to_rotation_matrix(2.0 * v))
    R = conversions.axis_angle_to_rotation_matrix(2.0 * v)
    torch.testing.assert_close(matrix_to_log_quaternion(R), conversions.rotation_matrix_to_axis_angle(R) / 2.0)
    torch.testing.assert_close(log_quaternion_to_quaternion(v), conversions.axis_angle_to_quaternion(2.0 * v))


def test_gradients_at_zero_rotation_are_the_known_limits() -> None:
    zero = torch.zeros(3, dtype=torch.float64)
    # R(v) = I + 2 [v]_x + O(|v|^2), so dR/dv_i = 2 hat(e_i).
    jacobian = torch.autograd.functional.jacobian(log_quaternion_to_matrix, zero)  # (3, 3, 3)
    hats = torch.zeros(3, 3, 3, dtype=torch.float64)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        hats[k, j, i], hats[j, k, i] = 2.0, -2.0
    torch.testing.assert_close(jacobian, hats, atol=1e-12, rtol=0)
    round_trip = torch.autograd.functional.jacobian(
        lambda x: matrix_to_log_quaternion(log_quaternion_to_matrix(x)), zero
    )
    torch.testing.assert_close(round_trip, torch.eye(3, dtype=torch.float64), atol=1e-12, rtol=0)
    from_identity = torch.autograd.functional.jacobian(matrix_to_log_quaternion, torch.eye(3, dtype=torch.float64))
    assert torch.all(torch.isfinite(from_identity))


def test_gradcheck_rotation_conversions() -> None:
    v = _random_log_quaternions(4).requires_grad_(True)
    assert torch.autograd.gradcheck(log_quaternion_to_matrix, (v,))
    R = log_quaternion_to_matrix(v.detach()).requires_grad_(True)
    assert torch.autograd.gradcheck(matrix_to_log_quaternion, (R,))


# ------------------------------------------------------------------------------------------------------------ SE(3)


def test_pose_vec_to_matrix_layout_and_leading_dims() -> None:
    translation = torch.randn(2, 5, 3, dtype=torch.float64)
    log_quat = _random_log_quaternions(10).reshape(2, 5, 3)
    T = pose_vec_to_matrix(translation, log_quat)
    assert T.shape == (2, 5, 4, 4)
    torch.testing.assert_close(T[..., :3, :3], log_quaternion_to_matrix(log_quat))
    torch.testing.assert_close(T[..., :3, 3], translation)
    torch.testing.assert_close(T[..., 3, :], torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64).expand(2, 5, 4))


def test_invert_and_compose() -> None:
    T = _random_poses(20)
    identity = torch.eye(4, dtype=torch.float64).expand(20, 4, 4)
    torch.testing.assert_close(compose_poses(T, invert_pose(T)), identity, atol=1e-12, rtol=0)
    torch.testing.assert_close(invert_pose(T), torch.linalg.inv(T))
    torch.testing.assert_close(invert_pose(T[:, :3, :]), invert_pose(T))  # (N, 3, 4) accepted
    A, B, C = _random_poses(3)
    torch.testing.assert_close(compose_poses(compose_poses(A, B), C), compose_poses(A, compose_poses(B, C)))
    # Applying T_b first: a point p goes to T_a (T_b p).
    p = torch.tensor([0.3, -1.2, 2.0, 1.0], dtype=torch.float64)
    torch.testing.assert_close(compose_poses(A, B[:3]) @ p, A @ (B @ p))


def test_chain_relative_poses_known_trajectory() -> None:
    # Each step: 1 m forward (+z) and a quarter turn about +y; four steps close a square back at the start.
    turn = torch.tensor([0.0, math.pi / 4, 0.0], dtype=torch.float64)
    step = pose_vec_to_matrix(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), turn)
    trajectory = chain_relative_poses(step.expand(4, 4, 4))
    assert trajectory.shape == (5, 4, 4)
    torch.testing.assert_close(trajectory[0], torch.eye(4, dtype=torch.float64))
    torch.testing.assert_close(trajectory[1, :3, 3], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(trajectory[4], torch.eye(4, dtype=torch.float64), atol=1e-12, rtol=0)


def test_chain_and_relative_are_inverse() -> None:
    absolute = _random_poses(6)
    absolute = compose_poses(invert_pose(absolute[:1]), absolute)  # P_0 = I
    relative = relative_poses(absolute)
    assert relative.shape == (5, 4, 4)
    torch.testing.assert_close(relative[2], invert_pose(absolute[2]) @ absolute[3])
    torch.testing.assert_close(chain_relative_poses(relative), absolute)
    torch.testing.assert_close(relative_poses(chain_relative_poses(relative)), relative)
    torch.testing.assert_close(relative_poses(absolute[:, :3, :]), relative)  # (N, 3, 4) accepted
    batched = torch.stack([relative, relative.flip(0)])
    assert chain_relative_poses(batched).shape == (2, 6, 4, 4)
    torch.testing.assert_close(chain_relative_poses(batched)[0], absolute)


def test_bad_input_names_the_argument() -> None:
    with pytest.raises(ValueError, match="log_quat"):
        log_quaternion_to_matrix(torch.zeros(5, 4))
    with pytest.raises(ValueError, match="rotation"):
        matrix_to_log_quaternion(torch.zeros(5, 3, 4))
    with pytest.raises(ValueError, match="quaternion"):
        quaternion_to_log_quaternion(torch.zeros(5, 3))
    with pytest.raises(ValueError, match="translation"):
        pose_vec_to_matrix(torch.zeros(2, 3), torch.zeros(3, 3))
    with pytest.raises(ValueError, match="pose"):
        invert_pose(torch.eye(3))
    with pytest.raises(ValueError, match="pose_b"):
        compose_poses(torch.eye(4), torch.zeros(4, 3))
    with pytest.raises(ValueError, match="relative"):
        chain_relative_poses(torch.eye(4))
    with pytest.raises(TypeError, match="log_quat"):
        log_quaternion_to_matrix([0.0, 0.0, 0.0])
