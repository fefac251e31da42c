"""Resize with intrinsics, mirror / flip-with-swap geometry, colour augmentation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from superdepth.data.transforms import ColourAugmentation, flip_with_swap, mirror_sample, resize_image, swap_stereo
from superdepth.geometry.pose import pose_vec_to_matrix


def _project(K: np.ndarray, point: np.ndarray) -> np.ndarray:
    p = K @ point
    return p[:2] / p[2]


def _blob_image(width, height, centre, sigma=2.5):
    u = np.arange(width)[None, :]
    v = np.arange(height)[:, None]
    blob = np.exp(-((u - centre[0]) ** 2 + (v - centre[1]) ** 2) / (2 * sigma**2))
    return Image.fromarray(np.repeat((255 * blob).round().astype(np.uint8)[..., None], 3, axis=2))


def _centroid(image: torch.Tensor) -> np.ndarray:
    weights = image[0].double().numpy()
    v, u = np.mgrid[: weights.shape[0], : weights.shape[1]]
    return np.array([(weights * u).sum(), (weights * v).sum()]) / weights.sum()


@pytest.mark.parametrize("size", [(128, 64), (97, 40), (400, 120)])
def test_resize_keeps_a_projected_point_on_the_same_relative_pixel(size):
    width, height = size
    raw_w, raw_h = 310, 94
    K = np.array([[180.0, 0.0, 152.3], [0.0, 180.0, 45.1], [0.0, 0.0, 1.0]])
    point = np.array([2.1, -0.8, 9.0])
    uv = _project(K, point)
    image, K_new = resize_image(_blob_image(raw_w, raw_h, uv, sigma=6.0), K, width, height)
    assert image.shape == (3, height, width) and image.dtype == torch.float32 and K_new.dtype == torch.float32
    uv_new = _project(K_new.double().numpy(), point)
    # Same position relative to the image span [-0.5, W - 0.5].
    np.testing.assert_allclose((uv_new + 0.5) / [width, height], (uv + 0.5) / [raw_w, raw_h], atol=1e-6)
    # And the image content moved there too (PIL's resize follows the same pixel-centre convention).
    np.testing.assert_allclose(_centroid(image), uv_new, atol=0.08)


def _sample(width=32, height=12, n_context=2, with_pose=True):
    generator = torch.Generator().manual_seed(3)
    sample = {
        "image": torch.rand(3, height, width, generator=generator),
        "stereo": torch.rand(3, height, width, generator=generator),
        "context": torch.rand(n_context, 3, height, width, generator=generator),
        "context_stereo": torch.rand(n_context, 3, height, width, generator=generator),
        "K": torch.tensor([[20.0, 0.0, 14.2], [0.0, 21.0, 6.3], [0.0, 0.0, 1.0]]),
        "baseline": torch.tensor(0.54),
        "camera": torch.tensor(2),
        "mirrored": torch.tensor(False),
    }
    if with_pose:
        translation = torch.tensor([[0.1, -0.05, 1.2], [-0.2, 0.02, -0.9]])[:n_context]
        log_quat = torch.tensor([[0.01, 0.05, -0.02], [-0.02, -0.04, 0.01]])[:n_context]
        sample["context_pose"] = pose_vec_to_matrix(translation, log_quat).float()
        sample["pose"] = pose_vec_to_matrix(torch.tensor([3.0, 1.0, -2.0]), torch.tensor([0.1, 0.2, 0.05])).float()
    return sample


def _pixel(K: torch.Tensor, point: torch.Tensor) -> torch.Tensor:
    p = K.double() @ point.double()
    return p[:2] / p[2]


def test_mirror_maps_projections_and_poses_consistently():
    sample = _sample()
    mirrored = mirror_sample(sample)
    width = sample["image"].shape[-1]
    M = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0], dtype=torch.float64))
    for point in (torch.tensor([1.0, 0.4, 8.0]), torch.tensor([-2.0, -0.3, 15.0])):
        u, v = _pixel(sample["K"], point)
        u_m, v_m = _pixel(mirrored["K"], (M[:3, :3] @ point.double()))
        assert float(u_m) == pytest.approx(width - 1 - float(u), abs=1e-5) and float(v_m) == pytest.approx(float(v))
        # The point seen from each context camera lands on the mirrored pixel too.
        for i in range(2):
            in_context = (
                sample["context_pose"][i].double() @ torch.cat([point.double(), torch.ones(1, dtype=torch.float64)])
            )[:3]
            mirrored_point = torch.cat([M[:3, :3] @ point.double(), torch.ones(1, dtype=torch.float64)])
            in_context_m = (mirrored["context_pose"][i].double() @ mirrored_point)[:3]
            uc, _ = _pixel(sample["K"], in_context)
            uc_m, _ = _pixel(mirrored["K"], in_context_m)
            assert float(uc_m) == pytest.approx(width - 1 - float(uc), abs=1e-4)
    assert torch.equal(mirrored["image"], sample["image"].flip(-1)) and bool(mirrored["mirrored"])


def test_swap_re_expresses_context_poses_in_the_partner_camera():
    sample = _sample()
    b = float(sample["baseline"])
    swapped = swap_stereo(sample, partner_offset_x=b)
    target_to_partner = torch.eye(4, dtype=torch.float64)
    target_to_partner[0, 3] = -b  # partner at +b along the target's x
    point = torch.tensor([0.7, -0.2, 6.0, 1.0], dtype=torch.float64)
    for i in range(2):
        # Partner at time t -> partner at the context time equals the rigid rig applied to the target's motion.
        expected = target_to_partner @ sample["context_pose"][i].double() @ point
        got = swapped["context_pose"][i].double() @ (target_to_partner @ point)
        torch.testing.assert_close(got, expected, atol=1e-5, rtol=0)
    torch.testing.assert_close(
        swapped["pose"].double() @ (target_to_partner @ point), sample["pose"].double() @ point, atol=1e-5, rtol=0
    )
    assert torch.equal(swapped["image"], sample["stereo"]) and torch.equal(swapped["context"], sample["context_stereo"])
    assert int(swapped["camera"]) == 3


def test_flip_with_swap_twice_is_the_identity():
    sample = _sample()
    twice = flip_with_swap(flip_with_swap(sample))
    for key in ("image", "stereo", "context", "context_stereo"):
        assert torch.equal(twice[key], sample[key])
    for key in ("K", "context_pose", "pose"):
        torch.testing.assert_close(twice[key], sample[key], atol=1e-5, rtol=0)
    assert int(twice["camera"]) == 2 and not bool(twice["mirrored"])
    once = flip_with_swap(sample)
    assert torch.equal(once["image"], sample["stereo"].flip(-1)) and bool(once["mirrored"]) and int(once["camera"]) == 3


def test_flip_with_swap_refuses_ground_truth():
    sample = _sample()
    sample["gt_depth"] = torch.ones(1, 5, 7)
    with pytest.raises(ValueError, match="gt_depth"):
        flip_with_swap(sample)


def test_colour_augmentation_is_godards_and_identical_for_all_views():
    augmentation = ColourAugmentation(probability=1.0)
    base = torch.rand(4, 3, 6, 8)
    batch = {"image": base, "stereo": base.clone(), "context": base[:, None].repeat(1, 2, 1, 1, 1), "K": torch.eye(3)}
    out = augmentation(batch, generator=torch.Generator().manual_seed(5))
    gamma, brightness, colour, apply = augmentation.sample_parameters(4, base.device, torch.Generator().manual_seed(5))
    expected = (base ** gamma.view(4, 1, 1, 1) * brightness.view(4, 1, 1, 1) * colour.view(4, 3, 1, 1)).clamp(0, 1)
    assert bool(apply.all())
    torch.testing.assert_close(out["image"], expected)
    torch.testing.assert_close(out["stereo"], expected)
    torch.testing.assert_close(out["context"][:, 1], expected)
    assert out["K"] is batch["K"]
    assert gamma.unique().numel() == 4 and colour.unique().numel() == 12  # one draw per sample and channel
    untouched = ColourAugmentation(probability=0.0)(batch)
    assert torch.equal(untouched["image"], base)
    with pytest.raises(ValueError, match="brightness_range"):
        ColourAugmentation(brightness_range=(2.0, 0.5))


def test_each_process_draws_its_own_colour_augmentation():
    from types import SimpleNamespace

    from superdepth.data.datamodule import KittiDataModule

    batch = {"image": torch.rand(4, 3, 8, 16, generator=torch.Generator().manual_seed(0))}
    augmented = []
    for rank in (0, 1):
        module = KittiDataModule(layout="raw", root="unused", augment={"colour": {"probability": 1.0}}, seed=3)
        module.trainer = SimpleNamespace(world_size=2, global_rank=rank)
        torch.manual_seed(7)  # what seed_everything gives every rank alike
        augmented.append(module.augment_batch(batch)["image"])
    # Two ranks, different samples each: the draws must differ too (they were the same, rank for rank).
    assert not torch.allclose(augmented[0], augmented[1])
    # One process keeps torch's global generator, as every run before: the same seed, the same draws.
    module.trainer = SimpleNamespace(world_size=1, global_rank=0)
    torch.manual_seed(7)
    first = module.augment_batch(batch)["image"]
    torch.manual_seed(7)
    torch.testing.assert_close(module.augment_batch(batch)["image"], first)
