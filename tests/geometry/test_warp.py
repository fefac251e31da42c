"""stereo_warp and view_warp: known shifts, validity masks, gradients, precision under autocast, bad input."""

from __future__ import annotations

import pytest
import torch

from superdepth.geometry.pose import pose_vec_to_matrix
from superdepth.geometry.warp import stereo_warp, view_warp


def _intrinsics(fx: float, fy: float, cx: float, cy: float, batch: int = 1, dtype=torch.float64) -> torch.Tensor:
    K = torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=dtype)
    return K.expand(batch, 3, 3).clone()


def _translation_pose(tx: float, ty: float = 0.0, tz: float = 0.0, batch: int = 1) -> torch.Tensor:
    pose = torch.eye(4, dtype=torch.float64).repeat(batch, 1, 1)
    pose[:, 0, 3], pose[:, 1, 3], pose[:, 2, 3] = tx, ty, tz
    return pose


# ---------------------------------------------------------------------------------------------------------- stereo


@pytest.mark.parametrize("shift", [1, 3])
def test_stereo_warp_reproduces_an_integer_shift_in_both_directions(shift: int) -> None:
    batch, channels, height, width = 2, 3, 6, 20
    left = torch.rand(batch, channels, height, width, dtype=torch.float64)
    # A point at left column x is seen at right column x - shift: right(x) = left(x + shift).
    right = torch.zeros_like(left)
    right[..., : width - shift] = left[..., shift:]
    disparity = torch.full((batch, 1, height, width), shift / width, dtype=torch.float64)

    left_rebuilt = stereo_warp(right, disparity, direction="right_to_left")
    torch.testing.assert_close(left_rebuilt[..., shift:], left[..., shift:], atol=1e-6, rtol=0)

    right_rebuilt = stereo_warp(left, disparity, direction="left_to_right")
    torch.testing.assert_close(right_rebuilt[..., : width - shift], right[..., : width - shift], atol=1e-6, rtol=0)


def test_stereo_warp_default_direction_is_right_to_left() -> None:
    source = torch.rand(1, 1, 4, 10, dtype=torch.float64)
    disparity = torch.full((1, 1, 4, 10), 0.2, dtype=torch.float64)
    torch.testing.assert_close(stereo_warp(source, disparity), stereo_warp(source, disparity, "right_to_left"))
    assert not torch.allclose(stereo_warp(source, disparity), stereo_warp(source, disparity, "left_to_right"))


def test_stereo_warp_half_pixel_shift_is_the_mean_of_neighbours() -> None:
    width = 8
    source = torch.rand(1, 2, 3, width, dtype=torch.float64)
    disparity = torch.full((1, 1, 3, width), 0.5 / width, dtype=torch.float64)
    out = stereo_warp(source, disparity, "right_to_left")
    expected = 0.5 * (source[..., :-1] + source[..., 1:])  # out(x) = source(x - 0.5)
    torch.testing.assert_close(out[..., 1:], expected, atol=1e-12, rtol=0)


def test_stereo_warp_zero_disparity_is_identity_and_border_padding_repeats_the_edge() -> None:
    source = torch.rand(1, 3, 5, 7, dtype=torch.float64)
    zero = torch.zeros(1, 1, 5, 7, dtype=torch.float64)
    torch.testing.assert_close(stereo_warp(source, zero), source, atol=1e-12, rtol=0)
    far = torch.full((1, 1, 5, 7), 2.0, dtype=torch.float64)  # samples two widths to the left
    border = stereo_warp(source, far, "right_to_left", padding_mode="border")
    torch.testing.assert_close(border, source[..., :1].expand_as(source), atol=1e-12, rtol=0)
    zeros = stereo_warp(source, far, "right_to_left", padding_mode="zeros")
    assert torch.count_nonzero(zeros) == 0


def test_stereo_warp_gradcheck_source_and_disparity() -> None:
    width = 5
    source = torch.rand(1, 1, 4, width, dtype=torch.float64, requires_grad=True)
    # Whole-pixel shift plus 0.3 px: sample positions stay away from integers, where bilinear has a kink.
    whole_pixels = torch.randint(0, 2, (1, 1, 4, width), dtype=torch.float64)
    disparity = ((whole_pixels + 0.3) / width).requires_grad_(True)
    for direction in ("right_to_left", "left_to_right"):
        for padding_mode in ("zeros", "border"):
            assert torch.autograd.gradcheck(
                lambda s, d, direction=direction, padding_mode=padding_mode: stereo_warp(s, d, direction, padding_mode),
                (source, disparity),
            )


def test_stereo_warp_matches_float32_under_bfloat16_autocast() -> None:
    # 128 px: a bfloat16 grid would be off by up to half a pixel here.
    source = torch.rand(2, 3, 16, 128)
    disparity = 0.05 + 0.25 * torch.rand(2, 1, 16, 128)
    reference = stereo_warp(source, disparity)
    with torch.autocast(device_type="cpu", dtype=torch.bfloat16):
        mixed = stereo_warp(source, disparity)
        from_half_source = stereo_warp(source.bfloat16(), disparity)
        from_half_disparity = stereo_warp(source, disparity.bfloat16())
    assert mixed.dtype == from_half_source.dtype == from_half_disparity.dtype == torch.float32
    torch.testing.assert_close(mixed, reference, atol=1e-6, rtol=0)
    # Half-precision inputs are only rounded once, on entry: the grid itself is built in float32.
    torch.testing.assert_close(from_half_source, stereo_warp(source.bfloat16().float(), disparity), atol=1e-6, rtol=0)
    torch.testing.assert_close(
        from_half_disparity, stereo_warp(source, disparity.bfloat16().float()), atol=1e-6, rtol=0
    )


def test_stereo_warp_rejects_bad_input() -> None:
    source = torch.rand(1, 3, 4, 6)
    with pytest.raises(ValueError, match="disparity"):
        stereo_warp(source, torch.rand(1, 1, 4, 5))
    with pytest.raises(ValueError, match="disparity"):
        stereo_warp(source, torch.rand(1, 2, 4, 6))
    with pytest.raises(ValueError, match="source"):
        stereo_warp(torch.rand(3, 4, 6), torch.rand(1, 1, 4, 6))
    with pytest.raises(ValueError, match="right_to_left.*left_to_right"):
        stereo_warp(source, torch.rand(1, 1, 4, 6), direction="up")
    with pytest.raises(ValueError, match="padding_mode"):
        stereo_warp(source, torch.rand(1, 1, 4, 6), padding_mode="wrap")


# ------------------------------------------------------------------------------------------------------ view warp


def test_view_warp_identity_pose_reproduces_the_source() -> None:
    source = torch.rand(2, 3, 8, 12, dtype=torch.float64)
    depth = 1.0 + 9.0 * torch.rand(2, 1, 8, 12, dtype=torch.float64)
    K = _intrinsics(10.0, 11.0, 5.5, 3.5, batch=2)
    warped, valid = view_warp(source, depth, torch.eye(4, dtype=torch.float64).repeat(2, 1, 1), K)
    torch.testing.assert_close(warped, source, atol=1e-9, rtol=0)
    assert torch.equal(valid, torch.ones_like(depth))


@pytest.mark.parametrize("tx, shift", [(1.0, 2), (-1.5, -3)])
def test_view_warp_translation_over_a_plane_shifts_by_fx_tx_over_z(tx: float, shift: int) -> None:
    height, width, fx, depth_z = 6, 16, 8.0, 4.0  # shift = fx * tx / Z pixels
    assert shift == fx * tx / depth_z
    source = torch.rand(1, 2, height, width, dtype=torch.float64)
    depth = torch.full((1, 1, height, width), depth_z, dtype=torch.float64)
    K = _intrinsics(fx, fx, 7.5, 2.5)
    warped, valid = view_warp(source, depth, _translation_pose(tx), K)

    # A target pixel u lands on source pixel u + shift.
    expected_valid = torch.zeros(width, dtype=torch.float64)
    if shift > 0:
        torch.testing.assert_close(warped[..., : width - shift], source[..., shift:], atol=1e-9, rtol=0)
        expected_valid[: width - shift] = 1.0
    else:
        torch.testing.assert_close(warped[..., -shift:], source[..., : width + shift], atol=1e-9, rtol=0)
        expected_valid[-shift:] = 1.0
    assert torch.equal(valid, expected_valid.expand(1, 1, height, width))


def test_view_warp_vertical_translation_and_points_behind_the_camera() -> None:
    height, width = 8, 6
    source = torch.rand(1, 1, height, width, dtype=torch.float64)
    depth = torch.full((1, 1, height, width), 2.0, dtype=torch.float64)
    K = _intrinsics(4.0, 4.0, 2.5, 3.5)
    warped, valid = view_warp(source, depth, _translation_pose(0.0, ty=1.0), K)  # 2 px down
    torch.testing.assert_close(warped[:, :, : height - 2], source[:, :, 2:], atol=1e-9, rtol=0)
    assert torch.equal(valid[0, 0, :, 0], torch.tensor([1.0] * (height - 2) + [0.0, 0.0], dtype=torch.float64))

    # Every point moved to z = -1. Target pixel (3, 3) goes to X = Y = 0.5, where fx * X + cx * Z = 0: it
    # projects onto pixel (0, 0), inside the image, and only its depth marks it invalid.
    K_behind = _intrinsics(4.0, 4.0, 2.0, 2.0)
    _, behind = view_warp(source, depth, _translation_pose(0.0, tz=-3.0), K_behind)
    assert torch.count_nonzero(behind) == 0


def test_view_warp_gradcheck_depth_and_pose_parameters() -> None:
    source = torch.rand(1, 1, 4, 5, dtype=torch.float64)
    depth = (2.0 + torch.rand(1, 1, 4, 5, dtype=torch.float64)).requires_grad_(True)
    translation = torch.tensor([[0.13, -0.07, 0.05]], dtype=torch.float64, requires_grad=True)
    log_quat = torch.tensor([[0.01, -0.02, 0.015]], dtype=torch.float64, requires_grad=True)
    K = _intrinsics(4.0, 4.0, 2.0, 1.5)

    def warp(depth_in: torch.Tensor, t: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
        return view_warp(source, depth_in, pose_vec_to_matrix(t, r), K)[0]

    assert torch.autograd.gradcheck(warp, (depth, translation, log_quat))


def test_view_warp_matches_float32_under_bfloat16_autocast() -> None:
    source = torch.rand(2, 3, 16, 128)
    depth = 5.0 + 20.0 * torch.rand(2, 1, 16, 128)
    pose = pose_vec_to_matrix(torch.tensor([[0.3, -0.05, 0.8]] * 2), torch.tensor([[0.01, 0.02, -0.005]] * 2))
    K = _intrinsics(100.0, 100.0, 63.5, 7.5, batch=2, dtype=torch.float32)
    reference, reference_valid = view_warp(source, depth, pose, K)
    with torch.autocast(device_type="cpu", dtype=torch.bfloat16):
        mixed, mixed_valid = view_warp(source, depth, pose, K)
    assert mixed.dtype == torch.float32 and mixed_valid.dtype == torch.float32
    torch.testing.assert_close(mixed, reference, atol=1e-6, rtol=0)
    assert torch.equal(mixed_valid, reference_valid)


def test_view_warp_rejects_bad_input() -> None:
    source = torch.rand(2, 3, 4, 6)
    depth = torch.rand(2, 1, 4, 6)
    pose = torch.eye(4).repeat(2, 1, 1)
    K = _intrinsics(4.0, 4.0, 2.5, 1.5, batch=2, dtype=torch.float32)
    with pytest.raises(ValueError, match="depth"):
        view_warp(source, depth[:1], pose, K)
    with pytest.raises(ValueError, match="T_target_to_source"):
        view_warp(source, depth, pose[:, :3, :3], K)
    with pytest.raises(ValueError, match="T_target_to_source"):
        view_warp(source, depth, pose[:1], K)
    with pytest.raises(ValueError, match="K"):
        view_warp(source, depth, pose, K[:1])
    with pytest.raises(ValueError, match="padding_mode"):
        view_warp(source, depth, pose, K, padding_mode="wrap")
    # (B, 3, 4) poses are accepted.
    warped, _ = view_warp(source, depth, pose[:, :3, :], K)
    torch.testing.assert_close(warped, source)
