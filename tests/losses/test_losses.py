"""Losses: SSIM, photometric error, regularisers, StereoLoss (Eq. 3) and MultiViewLoss (Eq. 8)."""

from __future__ import annotations

import math

import pytest
import torch

from superdepth.geometry.pose import invert_pose, pose_vec_to_matrix
from superdepth.geometry.warp import stereo_warp
from superdepth.losses import (
    MultiViewLoss,
    StereoLoss,
    edge_aware_smoothness,
    occlusion_regularization,
    photometric_error,
    ssim,
)
from superdepth.losses.objectives import _resize_image
from superdepth.losses.photometric import local_moments
from superdepth.losses.regularizers import edge_weights

HEIGHT, WIDTH = 16, 32
C1, C2 = 0.01**2, 0.03**2


def _ssim_against_constant(window: list[float], constant: float) -> float:
    """SSIM of a 3x3 window of x against a constant image, written out from the definition."""
    mu_x = sum(window) / 9.0
    var_x = sum(v * v for v in window) / 9.0 - mu_x**2
    # For a constant y: mu_y = constant, var_y = 0, cov_xy = 0.
    return (2 * mu_x * constant + C1) * C2 / ((mu_x**2 + constant**2 + C1) * (var_x + C2))


RAMP_3X3 = torch.arange(9, dtype=torch.float64).reshape(1, 1, 3, 3) / 8.0


def _stereo_pair(shift_px: int, batch: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    """(left, right) with left(x) = right(x - shift_px): the right camera sees the scene shifted left."""
    texture = torch.rand(batch, 3, HEIGHT, WIDTH + shift_px, generator=torch.Generator().manual_seed(1))
    return texture[..., :WIDTH].contiguous(), texture[..., shift_px : shift_px + WIDTH].contiguous()


def _constant(value: float, height: int = HEIGHT, width: int = WIDTH, batch: int = 2) -> torch.Tensor:
    return torch.full((batch, 1, height, width), value)


# --- SSIM and photometric error ---------------------------------------------------------------------------------


def test_ssim_of_identical_images_is_one_everywhere() -> None:
    image = torch.rand(2, 3, 5, 7, dtype=torch.float64)
    torch.testing.assert_close(ssim(image, image), torch.ones_like(image), rtol=0, atol=1e-12)
    flat = torch.full((1, 1, 4, 4), 0.3, dtype=torch.float64)
    torch.testing.assert_close(ssim(flat, flat), torch.ones_like(flat), rtol=0, atol=1e-12)


def test_ssim_against_constant_matches_hand_computation_inside_and_at_reflected_border() -> None:
    constant = torch.full_like(RAMP_3X3, 0.5)
    result = ssim(RAMP_3X3, constant)
    centre_window = [k / 8.0 for k in range(9)]
    # Reflection padding mirrors about the border pixel: around (0, 0) rows and columns read 1, 0, 1.
    corner_window = [k / 8.0 for k in (4, 3, 4, 1, 0, 1, 4, 3, 4)]
    assert result[0, 0, 1, 1].item() == pytest.approx(_ssim_against_constant(centre_window, 0.5), rel=1e-10)
    assert result[0, 0, 0, 0].item() == pytest.approx(_ssim_against_constant(corner_window, 0.5), rel=1e-10)


def test_ssim_is_smooth_enough_for_gradcheck() -> None:
    x = torch.rand(1, 2, 4, 5, dtype=torch.float64, requires_grad=True)
    y = torch.rand(1, 2, 4, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(ssim, (x, y))


def test_photometric_error_alpha_zero_is_channel_mean_l1() -> None:
    target = torch.zeros(2, 3, 4, 5)
    reconstruction = torch.tensor([0.1, -0.2, 0.3]).view(1, 3, 1, 1).expand(2, 3, 4, 5)
    error = photometric_error(target, reconstruction, alpha=0.0)
    assert error.shape == (2, 1, 4, 5)
    torch.testing.assert_close(error, torch.full((2, 1, 4, 5), 0.2))


def test_photometric_error_alpha_one_is_clipped_ssim_dissimilarity() -> None:
    constant = torch.full_like(RAMP_3X3, 0.5)
    error = photometric_error(RAMP_3X3, constant, alpha=1.0)
    expected_centre = (1.0 - _ssim_against_constant([k / 8.0 for k in range(9)], 0.5)) / 2.0
    assert error[0, 0, 1, 1].item() == pytest.approx(expected_centre, rel=1e-10)
    assert photometric_error(RAMP_3X3, RAMP_3X3, alpha=1.0).abs().max().item() < 1e-12
    mixed = photometric_error(RAMP_3X3, constant, alpha=0.85)
    l1 = (RAMP_3X3 - constant).abs()
    torch.testing.assert_close(mixed, 0.85 * error + 0.15 * l1)


def test_photometric_error_rejects_bad_arguments() -> None:
    image = torch.rand(1, 3, 4, 4)
    with pytest.raises(ValueError, match="alpha"):
        photometric_error(image, image, alpha=1.5)
    with pytest.raises(ValueError, match="same shape"):
        photometric_error(image, torch.rand(1, 3, 4, 5), alpha=0.85)
    with pytest.raises(ValueError, match=r"\(B, C, H, W\)"):
        photometric_error(image[0], image[0], alpha=0.85)


# --- regularisers -----------------------------------------------------------------------------------------------


def test_smoothness_is_zero_for_constant_disparity() -> None:
    image = torch.rand(2, 3, HEIGHT, WIDTH)
    assert edge_aware_smoothness(_constant(0.1), image).item() == 0.0


def test_smoothness_of_linear_ramps_with_constant_image() -> None:
    slope = 0.01
    ramp_x = (slope * torch.arange(WIDTH, dtype=torch.float32)).expand(2, 1, HEIGHT, WIDTH)
    ramp_y = (slope * torch.arange(HEIGHT, dtype=torch.float32)).view(HEIGHT, 1).expand(2, 1, HEIGHT, WIDTH)
    image = torch.full((2, 3, HEIGHT, WIDTH), 0.4)
    assert edge_aware_smoothness(ramp_x, image).item() == pytest.approx(slope, rel=1e-5)
    assert edge_aware_smoothness(ramp_y, image).item() == pytest.approx(slope, rel=1e-5)
    offset = 0.05
    normalised = edge_aware_smoothness(ramp_x + offset, image, mean_normalize=True).item()
    mean_disparity = offset + slope * (WIDTH - 1) / 2
    assert normalised == pytest.approx(slope / mean_disparity, rel=1e-4)


def test_smoothness_is_damped_at_image_edges_by_channel_mean_gradient() -> None:
    slope, edge = 0.01, 10
    ramp_x = (slope * torch.arange(WIDTH, dtype=torch.float32)).expand(1, 1, HEIGHT, WIDTH)
    image = torch.zeros(1, 3, HEIGHT, WIDTH)
    image[:, 0, :, edge:] = 1.0  # one channel of three steps by 1: channel-mean gradient 1/3
    expected = slope * ((WIDTH - 2) + math.exp(-1.0 / 3.0)) / (WIDTH - 1)
    assert edge_aware_smoothness(ramp_x, image).item() == pytest.approx(expected, rel=1e-5)


def test_occlusion_regularization_is_mean_absolute_disparity() -> None:
    disparity = torch.tensor([0.1, 0.2, 0.3, 0.6]).view(1, 1, 2, 2)
    assert occlusion_regularization(disparity).item() == pytest.approx(0.3)


def test_occlusion_regularization_of_float16_disparity_survives_a_large_loss_scale() -> None:
    # fp16 autocast (16-mixed, the V100 setting) hands the term float16 disparity; GradScaler starts at 2^16.
    disparity = torch.full((1, 1, 4, 4), 0.1, dtype=torch.float16, requires_grad=True)
    term = occlusion_regularization(disparity)
    assert term.dtype == torch.float32
    (term * 2.0**17).backward()
    assert torch.isfinite(disparity.grad).all() and disparity.grad.dtype == torch.float16
    assert float(disparity.grad[0, 0, 0, 0]) == pytest.approx(2.0**17 / 16)


def test_regularizers_reject_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        occlusion_regularization(torch.rand(1, 2, 4, 4))
    with pytest.raises(ValueError, match="match disparity"):
        edge_aware_smoothness(torch.rand(1, 1, 4, 4), torch.rand(1, 3, 4, 5))


# --- StereoLoss -------------------------------------------------------------------------------------------------

SHIFT_PX = 4  # divisible by 4, so the pair stays an exact integer shift at the 1/2 and 1/4 levels


def _pyramid(disparity_fraction: float) -> list[torch.Tensor]:
    return [_constant(disparity_fraction, HEIGHT // 2**i, WIDTH // 2**i) for i in range(3)]


@pytest.mark.parametrize("full_resolution", [False, True])
def test_perfect_stereo_pair_has_zero_interior_error_and_wrong_disparity_is_worse(full_resolution: bool) -> None:
    left, right = _stereo_pair(SHIFT_PX)
    loss_fn = StereoLoss(full_resolution=full_resolution)
    correct = _pyramid(SHIFT_PX / WIDTH)
    for level, disparity in enumerate(correct):
        error = loss_fn.error_map(disparity, left, right)
        shift_at_error_size = SHIFT_PX * error.shape[-1] // WIDTH
        # Columns whose 3x3 SSIM window reads only samples from inside the right image.
        interior = error[..., shift_at_error_size + 1 :]
        assert interior.abs().max().item() < 1e-5, f"level {level}"

    _, correct_terms = loss_fn(correct, left, right)
    _, wrong_terms = loss_fn(_pyramid(SHIFT_PX / 2 / WIDTH), left, right)
    _, zero_terms = loss_fn(_pyramid(0.0), left, right)
    assert correct_terms["photometric"] < 0.2 * wrong_terms["photometric"]
    assert correct_terms["photometric"] < 0.2 * zero_terms["photometric"]


def test_left_to_right_direction_reconstructs_the_right_view() -> None:
    left, right = _stereo_pair(SHIFT_PX)
    disparity = _constant(SHIFT_PX / WIDTH)
    error = StereoLoss(direction="left_to_right").error_map(disparity, right, left)
    assert error[..., : WIDTH - SHIFT_PX - 1].abs().max().item() < 1e-5
    wrong = StereoLoss(direction="right_to_left").error_map(disparity, right, left)
    assert wrong[..., SHIFT_PX + 1 :].mean() > 10 * error[..., : WIDTH - SHIFT_PX - 1].mean() + 0.05


def test_num_scales_uses_only_the_first_levels() -> None:
    left, right = _stereo_pair(SHIFT_PX)
    disparities = [torch.rand(2, 1, HEIGHT // 2**i, WIDTH // 2**i) * 0.2 for i in range(4)]
    loss_two, terms_two = StereoLoss(num_scales=2)(disparities, left, right)
    loss_all, terms_all = StereoLoss()(disparities, left, right)
    assert {k for k in terms_two if k.startswith("photometric/")} == {"photometric/0", "photometric/1"}
    assert {k for k in terms_all if k.startswith("photometric/")} == {f"photometric/{i}" for i in range(4)}
    torch.testing.assert_close(terms_two["photometric/1"], terms_all["photometric/1"])
    assert not torch.isclose(loss_two, loss_all)

    altered = disparities[:2] + [torch.rand_like(d) for d in disparities[2:]]
    torch.testing.assert_close(StereoLoss(num_scales=2)(altered, left, right)[0], loss_two)
    with pytest.raises(ValueError, match="num_scales=5"):
        StereoLoss(num_scales=5)(disparities, left, right)
    with pytest.raises(ValueError, match="num_scales"):
        StereoLoss(num_scales=0)


def test_full_resolution_compares_at_image_size() -> None:
    left, right = _stereo_pair(SHIFT_PX)
    half = torch.rand(2, 1, HEIGHT // 2, WIDTH // 2) * 0.2
    assert StereoLoss(full_resolution=True).reconstruct(half, right).shape == (2, 3, HEIGHT, WIDTH)
    assert StereoLoss(full_resolution=False).reconstruct(half, right).shape == (2, 3, HEIGHT // 2, WIDTH // 2)
    full = torch.rand(2, 1, HEIGHT, WIDTH) * 0.2
    _, terms_full = StereoLoss(full_resolution=True)([full, half], left, right)
    _, terms_level = StereoLoss(full_resolution=False)([full, half], left, right)
    # A full-resolution level is the same in both modes; the coarse one is measured at a different size.
    torch.testing.assert_close(terms_full["photometric/0"], terms_level["photometric/0"])
    assert not torch.isclose(terms_full["photometric/1"], terms_level["photometric/1"])
    torch.testing.assert_close(terms_full["smoothness/1"], terms_level["smoothness/1"])


def test_weights_and_per_level_smoothness_decay() -> None:
    left, right = _stereo_pair(SHIFT_PX)
    ramp = (0.002 * torch.arange(WIDTH, dtype=torch.float32)).expand(2, 1, HEIGHT, WIDTH).contiguous()
    levels = [ramp, ramp, ramp]  # the sub-pixel decoder's case: every level at full resolution
    smoothness = edge_aware_smoothness(ramp, left).item()
    occlusion = ramp.abs().mean().item()

    base, _ = StereoLoss(smoothness_weight=0.0, occlusion_weight=0.0)(levels, left, right)
    with_smoothness, terms = StereoLoss(smoothness_weight=0.1, occlusion_weight=0.0)(levels, left, right)
    with_occlusion, _ = StereoLoss(smoothness_weight=0.0, occlusion_weight=0.01)(levels, left, right)
    assert (with_smoothness - base).item() == pytest.approx(0.1 * smoothness * (1 + 0.5 + 0.25) / 3, rel=1e-4)
    assert (with_occlusion - base).item() == pytest.approx(0.01 * occlusion, rel=1e-4)
    for i in range(3):
        assert terms[f"smoothness/{i}"].item() == pytest.approx(smoothness, rel=1e-5)

    loss, terms = StereoLoss()(levels, left, right)
    torch.testing.assert_close(terms["photometric"] + terms["smoothness"] + terms["occlusion"], terms["total"])
    torch.testing.assert_close(terms["total"], loss.detach())


def test_gradient_reaches_every_disparity_level() -> None:
    left, right = _stereo_pair(SHIFT_PX)
    disparities = [(torch.rand(2, 1, HEIGHT // 2**i, WIDTH // 2**i) * 0.2).requires_grad_() for i in range(3)]
    loss, terms = StereoLoss()(disparities, left, right)
    loss.backward()
    for level, disparity in enumerate(disparities):
        assert disparity.grad is not None and torch.isfinite(disparity.grad).all(), f"level {level}"
        assert disparity.grad.abs().sum() > 0, f"level {level}"
    assert all(not value.requires_grad for value in terms.values())


def test_stereo_loss_rejects_bad_input() -> None:
    left, right = _stereo_pair(SHIFT_PX)
    loss_fn = StereoLoss()
    with pytest.raises(ValueError, match="at least one"):
        loss_fn([], left, right)
    with pytest.raises(TypeError, match="sequence"):
        loss_fn(_constant(0.1), left, right)
    with pytest.raises(ValueError, match=r"disparities\[1\]"):
        loss_fn([_constant(0.1), _constant(0.1, batch=3)], left, right)
    with pytest.raises(ValueError, match="image size"):
        loss_fn([_constant(0.1, HEIGHT * 2, WIDTH * 2)], left, right)
    with pytest.raises(ValueError, match="same shape"):
        loss_fn([_constant(0.1)], left, right[:1])
    with pytest.raises(ValueError, match="right_to_left"):
        StereoLoss(direction="up")


# --- MultiViewLoss ----------------------------------------------------------------------------------------------

PLANE_DEPTH, FOCAL = 4.0, 16.0


def _intrinsics(batch: int = 2) -> torch.Tensor:
    K = torch.tensor([[FOCAL, 0.0, (WIDTH - 1) / 2], [0.0, FOCAL, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
    return K.expand(batch, 3, 3).clone()


def _translation(tx: float, tz: float = 0.0, batch: int = 2) -> torch.Tensor:
    pose = torch.eye(4).repeat(batch, 1, 1)
    pose[:, 0, 3], pose[:, 2, 3] = tx, tz
    return pose


def _plane_scene(shift_px: int = 2) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, float]:
    """Target and context frames of a textured fronto-parallel plane; the context camera moved by tx.

    A target point at depth Z lands at u + f * tx / Z in the context, so context(u) = target(u - shift).
    """
    texture = torch.rand(2, 3, HEIGHT, WIDTH + shift_px, generator=torch.Generator().manual_seed(2))
    target = texture[..., shift_px:].contiguous()
    context = texture[..., :WIDTH].contiguous()
    depth = torch.full((2, 1, HEIGHT, WIDTH), PLANE_DEPTH)
    return target, context, depth, shift_px * PLANE_DEPTH / FOCAL


@pytest.mark.parametrize("alpha", [0.0, 0.05])
def test_multi_view_loss_is_small_for_the_true_pose_and_larger_for_a_wrong_one(alpha: float) -> None:
    target, context, depth, tx = _plane_scene()
    loss_fn = MultiViewLoss(alpha=alpha)
    contexts = context.unsqueeze(1)
    correct, terms = loss_fn(target, contexts, depth, _translation(tx).unsqueeze(1), _intrinsics())
    wrong, _ = loss_fn(target, contexts, depth, _translation(-tx).unsqueeze(1), _intrinsics())
    # Pixels that project past the right edge are masked out, not compared with zero padding.
    assert terms["valid_fraction"].item() == pytest.approx((WIDTH - 2) / WIDTH)
    if alpha == 0.0:
        assert correct.item() < 1e-6
    else:  # SSIM windows next to the masked columns read padded samples
        assert correct.item() < 0.01
    assert wrong.item() > 0.1


def test_min_reduction_is_the_per_pixel_minimum_and_not_above_mean() -> None:
    target = torch.rand(2, 3, HEIGHT, WIDTH)
    contexts = (target.unsqueeze(1) + 0.2 * torch.randn(2, 2, 3, HEIGHT, WIDTH)).clamp(0, 1)
    identity = torch.eye(4).expand(2, 2, 4, 4)
    depth = torch.full((2, 1, HEIGHT, WIDTH), PLANE_DEPTH)
    mean_loss, mean_terms = MultiViewLoss(reduction="mean")(target, contexts, depth, identity, _intrinsics())
    min_loss, _ = MultiViewLoss(reduction="min")(target, contexts, depth, identity, _intrinsics())
    errors = torch.stack([photometric_error(target, contexts[:, n], 0.05) for n in range(2)], dim=1)
    torch.testing.assert_close(min_loss, errors.min(dim=1).values.mean(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(mean_loss, errors.mean(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(mean_terms["photometric/1"], errors[:, 1].mean(), rtol=1e-5, atol=1e-6)
    assert min_loss < mean_loss


def test_min_reduction_picks_the_context_that_sees_the_pixel() -> None:
    target, context, depth, tx = _plane_scene()
    contexts = torch.stack([context, torch.rand_like(context)], dim=1)
    poses = torch.stack([_translation(tx), torch.eye(4).repeat(2, 1, 1)], dim=1)
    min_loss, terms = MultiViewLoss(alpha=0.0, reduction="min")(target, contexts, depth, poses, _intrinsics())
    # The identity pose sees every pixel, so the two columns the true pose misses come from the noise frame.
    assert terms["valid_fraction"].item() == 1.0
    expected = (target - contexts[:, 1]).abs().mean(dim=1)[..., WIDTH - 2 :].sum() / (2 * HEIGHT * WIDTH)
    assert min_loss.item() == pytest.approx(expected.item(), rel=1e-4)


@pytest.mark.parametrize("reduction", ["mean", "min"])
def test_multi_view_loss_with_nothing_visible_is_zero_with_finite_gradient(reduction: str) -> None:
    target, context, depth, _ = _plane_scene()
    depth = depth.clone().requires_grad_()
    behind = _translation(0.0, tz=-2 * PLANE_DEPTH).unsqueeze(1)  # every point ends up behind the camera
    loss, terms = MultiViewLoss(reduction=reduction)(target, context.unsqueeze(1), depth, behind, _intrinsics())
    loss.backward()
    assert loss.item() == 0.0 and terms["valid_fraction"].item() == 0.0
    assert depth.grad is not None and torch.isfinite(depth.grad).all()


def test_multi_view_gradient_reaches_depth_and_pose() -> None:
    target, context, depth, tx = _plane_scene()
    depth = (depth * 1.1).requires_grad_()
    pose = _translation(tx * 0.7).unsqueeze(1).requires_grad_()
    loss, _ = MultiViewLoss()(target, context.unsqueeze(1), depth, pose, _intrinsics())
    loss.backward()
    assert depth.grad is not None and depth.grad.abs().sum() > 0
    assert pose.grad is not None and pose.grad[..., 0, 3].abs().sum() > 0


def test_multi_view_loss_rejects_bad_input() -> None:
    target, context, depth, tx = _plane_scene()
    contexts, pose, K = context.unsqueeze(1), _translation(tx).unsqueeze(1), _intrinsics()
    loss_fn = MultiViewLoss()
    with pytest.raises(ValueError, match="resolution"):
        loss_fn(target, contexts, depth[..., ::2, ::2], pose, K)
    with pytest.raises(ValueError, match="contexts"):
        loss_fn(target, context, depth, pose, K)
    with pytest.raises(ValueError, match="T_target_to_context"):
        loss_fn(target, contexts, depth, pose[:, :, :2], K)
    with pytest.raises(ValueError, match=r"K must have shape \(2, 3, 3\)"):
        loss_fn(target, contexts, depth, pose, K[:1])
    with pytest.raises(ValueError, match="'mean', 'min'"):
        MultiViewLoss(reduction="sum")


# --- MultiViewLoss: the pull of the gradient towards the true motion -------------------------------------------
#
# A finely textured plane seen by a target camera and a context camera that moved (forward / backward, or turned).
# Both images are rendered exactly from the plane's texture, so the true T_target_to_context is known. Near a
# wrong motion, dL/dmotion must point towards the true one as strongly as a reference warp that only keeps samples
# whose whole bilinear footprint lies inside the context image: a sample in the half-pixel band at the border
# mixes in padding, and with zero padding its gradient pushes samples inwards, i.e. towards less motion.

PULL_H, PULL_W, PULL_FOCAL, PULL_DEPTH = 48, 96, 60.0, 6.0


def _plane_texture(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(3, ...) colour of the plane at metric plane coordinates x, y: periods of 2 px to 17 px at PULL_DEPTH."""
    channels = []
    for phase in (0.0, 1.3, 2.6):
        value = 0.5 + 0.12 * torch.sin(2 * math.pi * x / 0.25 + phase) * torch.cos(2 * math.pi * y / 0.31 - phase)
        value = value + 0.1 * torch.sin(2 * math.pi * (x + 0.7 * y) / 0.45 + 2 * phase)
        value = value + 0.08 * torch.cos(2 * math.pi * (0.6 * x - y) / 0.21 + phase)
        channels.append(value + 0.1 * torch.sin(2 * math.pi * x / 1.7 + phase))
    return torch.stack(channels)


def _pull_intrinsics() -> torch.Tensor:
    K = torch.tensor([[PULL_FOCAL, 0.0, (PULL_W - 1) / 2], [0.0, PULL_FOCAL, (PULL_H - 1) / 2], [0.0, 0.0, 1.0]])
    return K.double().unsqueeze(0)


def _render_plane(T_target_to_camera: torch.Tensor) -> torch.Tensor:
    """(1, 3, H, W) image of the plane z = PULL_DEPTH (target frame) seen by a camera at ``T_target_to_camera``."""
    from superdepth.geometry.camera import pixel_grid

    K = _pull_intrinsics()[0]
    grid = pixel_grid(1, PULL_H, PULL_W, dtype=torch.float64).reshape(2, -1)
    rays = torch.linalg.inv(K) @ torch.cat([grid, torch.ones_like(grid[:1])])  # camera frame, (3, H*W)
    rotation, translation = T_target_to_camera[:3, :3], T_target_to_camera[:3, 3:]
    # A camera point s * ray is the target point R^T (s * ray - t); it lies on the plane where its z is PULL_DEPTH.
    directions, origin = rotation.T @ rays, -(rotation.T @ translation)
    scale = (PULL_DEPTH - origin[2]) / directions[2]
    points = origin + scale * directions
    return _plane_texture(points[0], points[1]).reshape(1, 3, PULL_H, PULL_W)


def _footprint_reference_loss(target, context, depth, pose, K, alpha: float) -> torch.Tensor:
    """Eq. 8 with a warp that keeps only samples whose whole bilinear footprint is inside the context image."""
    import torch.nn.functional as F

    from superdepth.geometry.camera import backproject, project

    points = backproject(depth, torch.linalg.inv(K)).reshape(1, 3, -1)
    moved = pose[:, :3, :3] @ points + pose[:, :3, 3:]
    pixels, z = project(moved.reshape(1, 3, PULL_H, PULL_W), K)
    u, v = pixels[:, 0], pixels[:, 1]
    keep = ((u >= 0) & (u <= PULL_W - 1) & (v >= 0) & (v <= PULL_H - 1) & (z[:, 0] > 1e-6)).unsqueeze(1).double()
    grid = torch.stack([(2 * u + 1) / PULL_W - 1, (2 * v + 1) / PULL_H - 1], dim=-1)
    warped = F.grid_sample(context, grid, mode="bilinear", padding_mode="border", align_corners=False)
    error = photometric_error(target, warped, alpha)
    return (error * keep).sum() / keep.sum()


def _pull(loss_of: object, pose_of: object, value: float) -> float:
    parameter = torch.tensor(value, dtype=torch.float64, requires_grad=True)
    loss_of(pose_of(parameter)).backward()
    return float(parameter.grad)


def _translation_z(tz: torch.Tensor) -> torch.Tensor:
    return pose_vec_to_matrix(torch.stack([tz * 0, tz * 0, tz]), torch.zeros(3, dtype=torch.float64)).unsqueeze(0)


def _yaw(angle: torch.Tensor) -> torch.Tensor:
    half = angle / 2  # a log-quaternion holds half the rotation angle
    return pose_vec_to_matrix(torch.zeros(3, dtype=torch.float64), torch.stack([half * 0, half, half * 0])).unsqueeze(0)


@pytest.mark.parametrize(
    "make_pose, truth, errors",
    [
        # Towards t+1 the camera moved forward, target pixels flow outwards, and border samples enter the band.
        (_translation_z, -0.9, [-0.3, -0.2, -0.1, -0.05, -0.02, 0.02, 0.05, 0.1, 0.2, 0.3]),
        (_translation_z, 0.9, [-0.3, -0.2, -0.1, -0.05, -0.02, 0.02, 0.05, 0.1, 0.2, 0.3]),  # towards t-1
        (_yaw, math.radians(3.0), [math.radians(e) for e in (-1.0, -0.5, -0.2, 0.2, 0.5, 1.0)]),
        (_yaw, math.radians(-3.0), [math.radians(e) for e in (-1.0, -0.5, -0.2, 0.2, 0.5, 1.0)]),
    ],
    ids=["forward_t+1", "backward_t-1", "yaw_left", "yaw_right"],
)
def test_multi_view_gradient_pulls_towards_the_true_motion_like_a_footprint_masked_warp(make_pose, truth, errors):
    if make_pose is _translation_z:
        true_pose = _translation_z(torch.tensor(truth, dtype=torch.float64))
    else:
        true_pose = _yaw(torch.tensor(truth, dtype=torch.float64))
    target = _render_plane(torch.eye(4, dtype=torch.float64))
    context = _render_plane(true_pose[0])
    depth = torch.full((1, 1, PULL_H, PULL_W), PULL_DEPTH, dtype=torch.float64)
    K = _pull_intrinsics()
    loss_fn = MultiViewLoss(alpha=0.05)
    assert torch.allclose(invert_pose(invert_pose(true_pose)), true_pose)

    def production(pose):
        return loss_fn(target, context.unsqueeze(1), depth, pose.unsqueeze(1), K)[0]

    def reference(pose):
        return _footprint_reference_loss(target, context, depth, pose, K, 0.05)

    for error in errors:
        value = truth + error
        pull, reference_pull = _pull(production, make_pose, value), _pull(reference, make_pose, value)
        # The reference descends towards the truth: its gradient has the sign of the error.
        assert reference_pull * error > 0, (error, reference_pull)
        assert pull * error > 0, f"at error {error:+.4f} the gradient {pull:+.4g} points away from the true motion"
        assert abs(pull) >= 0.5 * abs(reference_pull), (
            f"at error {error:+.4f} the pull {pull:+.4g} is under half the footprint-masked warp's "
            f"{reference_pull:+.4g}"
        )


def _stereo_loss_level_by_level(loss: StereoLoss, levels, target, source) -> torch.Tensor:
    """Eq. 3 with every level computing its own target moments and edge weights (the loss before sharing)."""
    total = target.new_zeros(())
    for index, disparity in enumerate(levels):
        warp_disparity, warp_source = loss._aligned(disparity, source)
        size = tuple(disparity.shape[-2:])
        warp_target = target if loss.full_resolution else _resize_image(target, size)
        reconstruction = stereo_warp(warp_source, warp_disparity)
        photometric = photometric_error(warp_target, reconstruction, loss.alpha).mean()
        smoothness_image = _resize_image(target, size)
        smoothness = edge_aware_smoothness(disparity, smoothness_image)
        total = total + photometric + loss.smoothness_weight * smoothness / 2**index
        total = total + loss.occlusion_weight * occlusion_regularization(disparity)
    return total / len(levels)


@pytest.mark.parametrize("sizes, full_resolution", [("full", False), ("native", True), ("native", False)])
def test_sharing_the_target_terms_across_levels_changes_no_value_and_no_gradient(sizes, full_resolution) -> None:
    torch.manual_seed(0)
    target, source = torch.rand(2, 3, 32, 64, dtype=torch.float64), torch.rand(2, 3, 32, 64, dtype=torch.float64)
    shapes = [(32, 64)] * 4 if sizes == "full" else [(32 // 2**i, 64 // 2**i) for i in range(4)]
    levels = [(0.02 + 0.05 * torch.rand(2, 1, h, w, dtype=torch.float64)).requires_grad_() for h, w in shapes]
    loss_fn = StereoLoss(full_resolution=full_resolution)
    shared, _ = loss_fn(levels, target, source)
    shared_grads = torch.autograd.grad(shared, levels)
    separate = _stereo_loss_level_by_level(loss_fn, levels, target, source)
    separate_grads = torch.autograd.grad(separate, levels)
    torch.testing.assert_close(shared, separate, rtol=1e-14, atol=0)
    for a, b in zip(shared_grads, separate_grads):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-18)


def test_precomputed_moments_and_edge_weights_are_what_the_functions_compute() -> None:
    x, y = torch.rand(1, 3, 8, 9), torch.rand(1, 3, 8, 9)
    assert torch.equal(ssim(x, y, local_moments(x)), ssim(x, y))
    disparity = torch.rand(1, 1, 8, 9)
    assert torch.equal(
        edge_aware_smoothness(disparity, x, weights=edge_weights(x)), edge_aware_smoothness(disparity, x)
    )


def test_the_shared_target_terms_are_computed_once_for_four_full_resolution_levels() -> None:
    from torch.autograd.graph import saved_tensors_hooks

    target, source = torch.rand(2, 3, 32, 64), torch.rand(2, 3, 32, 64)
    levels = [(0.02 + 0.05 * torch.rand(2, 1, 32, 64)).requires_grad_() for _ in range(4)]

    def saved_elements(compute) -> int:
        """Elements the backward pass keeps alive: each saved storage once, however many ops save it."""
        storages = {}
        with saved_tensors_hooks(
            lambda t: storages.setdefault(t.untyped_storage().data_ptr(), t.numel()) and t, lambda t: t
        ):
            compute()
        return sum(storages.values())

    shared = saved_elements(lambda: StereoLoss()(levels, target, source))
    separate = saved_elements(lambda: _stereo_loss_level_by_level(StereoLoss(), levels, target, source))
    # Kept once instead of four times: the target's local mean (2, 3, 32, 64; its variance enters a sum, which saves
    # nothing) and its two edge-weight maps (2, 1, 32, 63) and (2, 1, 31, 64).
    assert separate - shared == 3 * (2 * 3 * 32 * 64 + 2 * 32 * 63 + 2 * 31 * 64)
