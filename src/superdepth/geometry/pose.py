"""Rotations as log-quaternions and rigid transforms in SE(3).

Rotation parameterisation of the SuperDepth paper (Pillai et al., ICRA 2019): the logarithm ``v`` of a unit
quaternion, ``q = (cos|v|, sin|v| * v / |v|)``, so ``|v|`` is **half** the rotation angle. Quaternions are
``(w, x, y, z)``
(real part first, Hamilton convention); rotation matrices act on column vectors from the left.

Poses are ``(..., 4, 4)`` homogeneous matrices ``[[R, t], [0, 1]]``; functions that read a pose also accept the
``(..., 3, 4)`` form ``[R | t]`` and always return ``(..., 4, 4)``. Translations are in metres.

The quaternion conversions are kornia's (``kornia.geometry.conversions``), whose conventions match ours exactly
(checked in ``tests/geometry/test_pose.py``): ``quaternion_log_to_exp`` is the map above, finite gradients at
``v = 0``; ``rotation_matrix_to_quaternion`` takes the trace branch when ``trace(R) > 0`` and otherwise the branch
of the largest diagonal entry (Shepperd-style), so it never divides by a vanishing component and is stable at and
near 180 degrees. What kornia leaves to the caller, and this module adds, is the choice of the
``w >= 0`` hemisphere, so that ``matrix_to_log_quaternion`` always returns ``|v| <= pi/2``.
"""

from __future__ import annotations

import torch
from kornia.geometry import conversions

from superdepth.checks import check_shape, check_tensor

__all__ = [
    "log_quaternion_to_quaternion",
    "quaternion_to_log_quaternion",
    "log_quaternion_to_matrix",
    "matrix_to_log_quaternion",
    "pose_vec_to_matrix",
    "invert_pose",
    "compose_poses",
    "chain_relative_poses",
    "relative_poses",
]


def _as_homogeneous(pose: object, name: str) -> torch.Tensor:
    """Validate a ``(..., 4, 4)`` or ``(..., 3, 4)`` pose and return it as ``(..., 4, 4)``."""
    pose = check_tensor(pose, name)
    if pose.dim() < 2 or pose.shape[-2:] not in ((4, 4), (3, 4)):
        raise ValueError(f"{name} must have shape (..., 4, 4) or (..., 3, 4), got {tuple(pose.shape)}")
    if pose.shape[-2] == 4:
        return pose
    bottom = torch.zeros(*pose.shape[:-2], 1, 4, dtype=pose.dtype, device=pose.device)
    bottom[..., 0, 3] = 1.0
    return torch.cat([pose, bottom], dim=-2)


def log_quaternion_to_quaternion(log_quat: torch.Tensor) -> torch.Tensor:
    """Unit quaternion ``(cos|v|, sin|v| v/|v|)`` of a log-quaternion.

    Args:
        log_quat: ``(..., 3)`` log-quaternion ``v``; ``|v|`` is half the rotation angle, radians.

    Returns:
        ``(..., 4)`` unit quaternion ``(w, x, y, z)``; ``w < 0`` when ``|v| > pi/2`` (the map is not folded).
        Gradients are finite at ``v = 0``.
    """
    log_quat = check_shape(log_quat, "log_quat", ("...", 3))
    return conversions.quaternion_log_to_exp(log_quat)


def quaternion_to_log_quaternion(quaternion: torch.Tensor) -> torch.Tensor:
    """Log-quaternion of a (not necessarily unit) quaternion, on the ``w >= 0`` hemisphere.

    Args:
        quaternion: ``(..., 4)`` quaternion ``(w, x, y, z)``; normalised first. ``q`` and ``-q`` are the same
            rotation, and the one with ``w >= 0`` is used, so the result satisfies ``|v| <= pi/2``.

    Returns:
        ``(..., 3)`` log-quaternion ``v`` (half the axis-angle vector), radians.
    """
    quaternion = check_shape(quaternion, "quaternion", ("...", 4))
    unit = conversions.normalize_quaternion(quaternion)
    # Fold the double cover; at w == 0 (a half turn) either sign is the same rotation, keep the input's.
    hemisphere = torch.where(unit[..., :1] < 0, -torch.ones_like(unit[..., :1]), torch.ones_like(unit[..., :1]))
    return conversions.quaternion_exp_to_log(unit * hemisphere)


def log_quaternion_to_matrix(log_quat: torch.Tensor) -> torch.Tensor:
    """Rotation matrix of a log-quaternion.

    Args:
        log_quat: ``(..., 3)`` log-quaternion ``v``; rotation by angle ``2|v|`` (radians) about ``v/|v|``.

    Returns:
        ``(..., 3, 3)`` rotation matrix (orthonormal, det 1). Gradients are finite at ``v = 0``.
    """
    return conversions.quaternion_to_rotation_matrix(log_quaternion_to_quaternion(log_quat))


def matrix_to_log_quaternion(rotation: torch.Tensor) -> torch.Tensor:
    """Log-quaternion of a rotation matrix.

    Args:
        rotation: ``(..., 3, 3)`` rotation matrix.

    Returns:
        ``(..., 3)`` log-quaternion with ``|v| <= pi/2`` (half the rotation angle, radians). Stable near the
        identity (finite gradients at ``R = I``) and near / at 180 degrees, where ``v`` and ``-v`` of length
        ``pi/2`` are the same rotation and either may be returned.
    """
    rotation = check_shape(rotation, "rotation", ("...", 3, 3))
    return quaternion_to_log_quaternion(conversions.rotation_matrix_to_quaternion(rotation))


def pose_vec_to_matrix(translation: torch.Tensor, log_quat: torch.Tensor) -> torch.Tensor:
    """Rigid transform ``[[R(v), t], [0, 1]]`` from a translation and a log-quaternion.

    Args:
        translation: ``(..., 3)`` translation, metres.
        log_quat: ``(..., 3)`` log-quaternion (same leading dimensions), radians (half-angle).

    Returns:
        ``(..., 4, 4)`` homogeneous transform, e.g. ``(B, N, 3)`` inputs give ``(B, N, 4, 4)``.
    """
    translation = check_shape(translation, "translation", ("...", 3))
    log_quat = check_shape(log_quat, "log_quat", ("...", 3))
    if translation.shape != log_quat.shape:
        raise ValueError(
            f"translation and log_quat must have the same shape (..., 3), got translation "
            f"{tuple(translation.shape)} and log_quat {tuple(log_quat.shape)}"
        )
    rotation = log_quaternion_to_matrix(log_quat).to(translation.dtype)
    top = torch.cat([rotation, translation.unsqueeze(-1)], dim=-1)  # (..., 3, 4)
    return _as_homogeneous(top, "pose")


def invert_pose(pose: torch.Tensor) -> torch.Tensor:
    """Inverse of a rigid transform in closed form, ``[[R^T, -R^T t], [0, 1]]``.

    Args:
        pose: ``(..., 4, 4)`` or ``(..., 3, 4)`` rigid transform (``R`` assumed orthonormal).

    Returns:
        ``(..., 4, 4)`` inverse transform.
    """
    pose = _as_homogeneous(pose, "pose")
    rotation_t = pose[..., :3, :3].transpose(-1, -2)
    translation = -rotation_t @ pose[..., :3, 3:]
    return _as_homogeneous(torch.cat([rotation_t, translation], dim=-1), "pose")


def compose_poses(pose_a: torch.Tensor, pose_b: torch.Tensor) -> torch.Tensor:
    """Composition ``T_a @ T_b`` (apply ``T_b`` first).

    Args:
        pose_a, pose_b: ``(..., 4, 4)`` or ``(..., 3, 4)`` rigid transforms; leading dimensions broadcast.

    Returns:
        ``(..., 4, 4)`` composed transform.
    """
    return _as_homogeneous(pose_a, "pose_a") @ _as_homogeneous(pose_b, "pose_b")


def chain_relative_poses(relative: torch.Tensor) -> torch.Tensor:
    """Absolute camera-to-world poses from consecutive relative poses.

    Args:
        relative: ``(..., N, 4, 4)`` or ``(..., N, 3, 4)``; ``relative[i] = inv(P_i) @ P_{i+1}``, the transform from
            camera ``i + 1`` to camera ``i``.

    Returns:
        ``(..., N + 1, 4, 4)`` camera-to-world poses with ``P_0 = I`` and ``P_{i+1} = P_i @ relative[i]``.
    """
    relative = _as_homogeneous(relative, "relative")
    if relative.dim() < 3:
        raise ValueError(f"relative must have shape (..., N, 4, 4), got {tuple(relative.shape)}")
    identity = torch.eye(4, dtype=relative.dtype, device=relative.device).expand(*relative.shape[:-3], 4, 4)
    # A Python loop, not an in-place cumulative product, so autograd sees every step.
    poses = [identity]
    for step in relative.unbind(dim=-3):
        poses.append(poses[-1] @ step)
    return torch.stack(poses, dim=-3)


def relative_poses(poses: torch.Tensor) -> torch.Tensor:
    """Consecutive relative poses from absolute ones; the inverse of :func:`chain_relative_poses`.

    Args:
        poses: ``(..., N, 4, 4)`` or ``(..., N, 3, 4)`` camera-to-world poses, ``N >= 1``.

    Returns:
        ``(..., N - 1, 4, 4)`` with ``out[i] = inv(P_i) @ P_{i+1}`` (camera ``i + 1`` to camera ``i``).
    """
    poses = _as_homogeneous(poses, "poses")
    if poses.dim() < 3 or poses.shape[-3] < 1:
        raise ValueError(f"poses must have shape (..., N, 4, 4) with N >= 1, got {tuple(poses.shape)}")
    return invert_pose(poses[..., :-1, :, :]) @ poses[..., 1:, :, :]
