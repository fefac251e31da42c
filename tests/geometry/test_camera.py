"""Camera model: back-projection / projection, intrinsics under resize and crop, disparity <-> depth."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from superdepth.geometry.camera import (
    backproject,
    crop_intrinsics,
    depth_to_disparity,
    disparity_to_depth,
    pixel_grid,
    project,
    scale_intrinsics,
)


def _random_intrinsics(batch: int, width: int, height: int) -> torch.Tensor:
    K = torch.zeros(batch, 3, 3, dtype=torch.float64)
    K[:, 0, 0] = width * (0.5 + torch.rand(batch, dtype=torch.float64))
    K[:, 1, 1] = height * (0.5 + torch.rand(batch, dtype=torch.float64))
    K[:, 0, 2] = width * (0.4 + 0.2 * torch.rand(batch, dtype=torch.float64))
    K[:, 1, 2] = height * (0.4 + 0.2 * torch.rand(batch, dtype=torch.float64))
    K[:, 2, 2] = 1.0
    return K


def _project_point(K: torch.Tensor, point: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) intrinsics, (B, 3) points -> (B, 2) pixels, via the public ``project``."""
    pixels, _ = project(point.reshape(-1, 3, 1, 1), K)
    return pixels.reshape(-1, 2)


def test_pixel_grid_holds_column_then_row() -> None:
    grid = pixel_grid(2, 3, 4, dtype=torch.float64)
    assert grid.shape == (2, 2, 3, 4)
    assert torch.equal(grid[1, 0, 2], torch.tensor([0.0, 1.0, 2.0, 3.0], dtype=torch.float64))
    assert torch.equal(grid[1, 1, :, 3], torch.tensor([0.0, 1.0, 2.0], dtype=torch.float64))


def test_backproject_then_project_returns_the_pixel_grid() -> None:
    batch, height, width = 3, 8, 12
    K = _random_intrinsics(batch, width, height)
    depth = 0.5 + 30.0 * torch.rand(batch, 1, height, width, dtype=torch.float64)
    points = backproject(depth, torch.linalg.inv(K))
    assert points.shape == (batch, 3, height, width)
    torch.testing.assert_close(points[:, 2:3], depth)
    pixels, z = project(points, K)
    torch.testing.assert_close(pixels, pixel_grid(batch, height, width, dtype=torch.float64))
    torch.testing.assert_close(z, depth)


def test_backproject_known_points() -> None:
    K = torch.tensor([[[100.0, 0.0, 4.0], [0.0, 50.0, 2.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    depth = torch.full((1, 1, 5, 9), 10.0, dtype=torch.float64)
    points = backproject(depth, torch.linalg.inv(K))
    torch.testing.assert_close(points[0, :, 2, 4], torch.tensor([0.0, 0.0, 10.0], dtype=torch.float64))
    # One pixel right of the principal point at depth 10 m: X = 10 * 1 / 100.
    torch.testing.assert_close(points[0, :, 2, 5], torch.tensor([0.1, 0.0, 10.0], dtype=torch.float64))
    torch.testing.assert_close(points[0, :, 4, 4], torch.tensor([0.0, 0.4, 10.0], dtype=torch.float64))


def test_project_keeps_points_behind_the_camera_finite() -> None:
    K = torch.eye(3, dtype=torch.float64).unsqueeze(0)
    points = torch.tensor([1.0, 1.0, -2.0], dtype=torch.float64).reshape(1, 3, 1, 1)
    pixels, z = project(points, K, eps=1e-3)
    assert torch.all(torch.isfinite(pixels))
    assert z.item() == -2.0


@pytest.mark.parametrize("new_size", [(64, 32), (30, 50), (128, 17)])
def test_scale_intrinsics_keeps_the_relative_pixel_of_a_point(new_size: tuple[int, int]) -> None:
    width, height = 48, 24
    new_width, new_height = new_size
    K = _random_intrinsics(4, width, height)
    K_scaled = scale_intrinsics(K, new_width / width, new_height / height)
    points = torch.randn(4, 3, dtype=torch.float64) + torch.tensor([0.0, 0.0, 5.0], dtype=torch.float64)
    before = _project_point(K, points)
    after = _project_point(K_scaled, points)
    size = torch.tensor([width, height], dtype=torch.float64)
    new = torch.tensor([new_width, new_height], dtype=torch.float64)
    torch.testing.assert_close((after + 0.5) / new, (before + 0.5) / size)


def test_scale_intrinsics_agrees_with_interpolate_align_corners_false() -> None:
    # A column-index ramp resized by bilinear interpolation holds, at each new pixel, the old column it samples.
    width, new_width = 40, 24
    ramp = torch.arange(width, dtype=torch.float64).expand(1, 1, 6, width)
    resized = F.interpolate(ramp, size=(6, new_width), mode="bilinear", align_corners=False)
    K = torch.tensor([[[30.0, 0.0, 17.3], [0.0, 30.0, 2.5], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    K_scaled = scale_intrinsics(K, new_width / width, 1.0)
    # The principal point's new column, read back through the resized ramp, is the old principal point.
    cx_new = K_scaled[0, 0, 2]
    left = int(cx_new.floor())
    frac = cx_new - left
    sampled = (1 - frac) * resized[0, 0, 0, left] + frac * resized[0, 0, 0, left + 1]
    torch.testing.assert_close(sampled, K[0, 0, 2])
    torch.testing.assert_close(K_scaled[0, 0, 0], K[0, 0, 0] * new_width / width)


def test_scale_intrinsics_known_values_and_per_sample_scales() -> None:
    K = torch.tensor([[[721.5, 0.0, 609.5], [0.0, 721.5, 172.8], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    scaled = scale_intrinsics(K, 0.5, 0.25)
    expected = torch.tensor(
        [[[360.75, 0.0, (609.5 + 0.5) * 0.5 - 0.5], [0.0, 180.375, (172.8 + 0.5) * 0.25 - 0.5], [0.0, 0.0, 1.0]]],
        dtype=torch.float64,
    )
    torch.testing.assert_close(scaled, expected)
    torch.testing.assert_close(K[0, 0, 0], torch.tensor(721.5, dtype=torch.float64))  # input untouched
    two = K.expand(2, 3, 3)
    per_sample = scale_intrinsics(two, torch.tensor([0.5, 2.0]), torch.tensor([0.25, 1.0]))
    torch.testing.assert_close(per_sample[0], expected[0])
    torch.testing.assert_close(per_sample[1], scale_intrinsics(K, 2.0, 1.0)[0])


def test_crop_intrinsics_shifts_the_principal_point() -> None:
    K = _random_intrinsics(2, 40, 30)
    cropped = crop_intrinsics(K, 7, 3)
    points = torch.randn(2, 3, dtype=torch.float64) + torch.tensor([0.0, 0.0, 4.0], dtype=torch.float64)
    torch.testing.assert_close(
        _project_point(cropped, points), _project_point(K, points) - torch.tensor([7.0, 3.0], dtype=torch.float64)
    )
    per_sample = crop_intrinsics(K, torch.tensor([1.0, 5.0]), torch.tensor([2.0, 0.0]))
    torch.testing.assert_close(per_sample[:, 0, 2], K[:, 0, 2] - torch.tensor([1.0, 5.0], dtype=torch.float64))
    torch.testing.assert_close(per_sample[:, 1, 2], K[:, 1, 2] - torch.tensor([2.0, 0.0], dtype=torch.float64))


def test_disparity_to_depth_known_value_and_round_trip() -> None:
    disparity = torch.full((1, 1, 2, 3), 0.05, dtype=torch.float64)
    depth = disparity_to_depth(disparity, focal=721.5, baseline=0.54, width=1242)
    torch.testing.assert_close(depth, torch.full_like(disparity, 721.5 * 0.54 / (0.05 * 1242)))
    assert abs(depth[0, 0, 0, 0].item() - 6.273913) < 1e-6  # 389.61 / 62.1 m
    random_disparity = 0.001 + 0.3 * torch.rand(2, 1, 4, 5, dtype=torch.float64)
    focal = torch.tensor([721.5, 707.0], dtype=torch.float64)
    baseline = torch.tensor([0.54, 0.53], dtype=torch.float64)
    depth = disparity_to_depth(random_disparity, focal, baseline, 1242)
    torch.testing.assert_close(depth[1], 707.0 * 0.53 / (random_disparity[1] * 1242))
    torch.testing.assert_close(depth_to_disparity(depth, focal, baseline, 1242), random_disparity)


def test_principal_points_that_differ_enter_depth_as_a_disparity_offset() -> None:
    # Points seen by a rectified pair whose right camera has its principal point doffs px further right
    # (Middlebury's calib.txt): the observed shift x_l - x_r is f B / Z - doffs, not f B / Z.
    f, baseline, width, cx_left, doffs = 3979.911, 0.193001, 2964, 1244.772, 124.343
    x = torch.tensor([[-0.4, 0.0, 0.7]], dtype=torch.float64)
    z = torch.tensor([[1.5, 3.0, 8.0]], dtype=torch.float64)
    x_left = f * x / z + cx_left
    x_right = f * (x - baseline) / z + cx_left + doffs
    observed = (x_left - x_right) / width
    offset = doffs / width
    torch.testing.assert_close(disparity_to_depth(observed, f, baseline, width, disparity_offset=offset), z)
    # Middlebury's own formula, Z = f B / (d + doffs), on one value: 100 px of shift is 3.424 m.
    one = disparity_to_depth(torch.tensor([100.0 / width]), f, baseline, width, disparity_offset=offset)
    assert one.item() == pytest.approx(f * baseline / (100.0 + doffs)) and one.item() == pytest.approx(3.4239, abs=1e-4)
    torch.testing.assert_close(depth_to_disparity(z, f, baseline, width, disparity_offset=offset), observed)
    # Per image as (B,), like focal and baseline.
    batch = torch.full((2, 1, 2, 2), 0.05, dtype=torch.float64)
    per_image = disparity_to_depth(batch, f, baseline, width, disparity_offset=torch.tensor([0.0, 0.05]))
    torch.testing.assert_close(per_image[1], per_image[0] / 2)


def test_disparity_depth_divisions_are_guarded() -> None:
    depth = disparity_to_depth(torch.tensor([0.0, -0.1]), 720.0, 0.5, 1000, min_disparity=1e-4)
    torch.testing.assert_close(depth, torch.full((2,), 720.0 * 0.5 / (1e-4 * 1000)))
    disparity = depth_to_disparity(torch.tensor([0.0]), 720.0, 0.5, 1000, min_depth=0.01)
    torch.testing.assert_close(disparity, torch.tensor([720.0 * 0.5 / (0.01 * 1000)]))


def test_bad_input_names_the_argument() -> None:
    K = torch.eye(3).unsqueeze(0)
    with pytest.raises(ValueError, match="depth"):
        backproject(torch.rand(1, 2, 4, 4), K)
    with pytest.raises(ValueError, match="K_inv"):
        backproject(torch.rand(2, 1, 4, 4), K)
    with pytest.raises(ValueError, match="points"):
        project(torch.rand(1, 2, 4, 4), K)
    with pytest.raises(ValueError, match="K"):
        project(torch.rand(1, 3, 4, 4), torch.eye(4).unsqueeze(0))
    with pytest.raises(ValueError, match="focal"):
        disparity_to_depth(torch.rand(2, 1, 4, 4), torch.tensor([1.0, 2.0, 3.0]), 0.5, 100)
    with pytest.raises(ValueError, match="width"):
        disparity_to_depth(torch.rand(2, 1, 4, 4), 700.0, 0.5, 0)
    with pytest.raises(ValueError, match="scale_x"):
        scale_intrinsics(K.expand(2, 3, 3), torch.tensor([1.0, 2.0, 3.0]), 1.0)
    with pytest.raises(ValueError, match="K"):
        crop_intrinsics(torch.eye(4), 1, 1)
    with pytest.raises(TypeError, match="baseline"):
        depth_to_disparity(torch.rand(1, 1, 2, 2), 700.0, "0.54", 100)
