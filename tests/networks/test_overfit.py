"""DispNet + StereoLoss overfit one synthetic stereo pair with a known constant disparity."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from superdepth.geometry.warp import stereo_warp
from superdepth.losses.objectives import StereoLoss
from superdepth.networks.dispnet import DispNet

WIDTH, HEIGHT = 128, 64
TRUE_DISPARITY_PX = 8
STEPS = 50


def _smooth_noise(height: int, width: int, octaves: tuple[int, ...] = (8, 16, 32, 64)) -> torch.Tensor:
    """(1, 3, height, width) in [0, 1]: bicubic-upsampled uniform noise at several feature sizes (px).

    Coarse octaves weigh more, so the photometric error has a wide basin around the true disparity.
    """
    image = torch.zeros(1, 3, height, width)
    for size in octaves:
        noise = torch.rand(1, 3, height // size + 2, width // size + 2)
        weight = (size / max(octaves)) ** 0.5
        image += weight * F.interpolate(noise, size=(height, width), mode="bicubic", align_corners=False)
    image -= image.amin(dim=(2, 3), keepdim=True)
    return image / image.amax(dim=(2, 3), keepdim=True)


def _stereo_pair() -> tuple[torch.Tensor, torch.Tensor]:
    """Left and right views of a fronto-parallel textured plane: left(x) = right(x - d)."""
    texture = _smooth_noise(HEIGHT, WIDTH + TRUE_DISPARITY_PX)
    return texture[..., :WIDTH], texture[..., TRUE_DISPARITY_PX : WIDTH + TRUE_DISPARITY_PX]


def test_synthetic_pair_follows_the_warp_convention() -> None:
    left, right = _stereo_pair()
    disparity = torch.full((1, 1, HEIGHT, WIDTH), TRUE_DISPARITY_PX / WIDTH)
    reconstruction = stereo_warp(right, disparity, direction="right_to_left")
    visible = slice(TRUE_DISPARITY_PX + 1, None)  # the left border is not seen by the right camera
    torch.testing.assert_close(reconstruction[..., visible], left[..., visible], atol=1e-5, rtol=0)


def _interior_mean_px(disparity: torch.Tensor) -> float:
    return float(disparity[..., 8:-8, 16:-16].mean()) * WIDTH


@pytest.mark.parametrize("upsampler", ["subpixel", "resize_conv"])
def test_dispnet_overfits_a_constant_disparity_pair(upsampler: str) -> None:
    torch.manual_seed(0)
    left, right = _stereo_pair()
    net = DispNet(disp_upsampler=upsampler, width_multiplier=0.25)
    loss_fn = StereoLoss()
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    photometric = []
    for step in range(STEPS):
        disparities = net(left)
        loss, terms = loss_fn(disparities, left, right)
        if step == 0:
            initial_px = _interior_mean_px(disparities[0].detach())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        photometric.append(float(terms["photometric"]))
    with torch.no_grad():
        final_px = _interior_mean_px(net(left)[0])
    assert abs(initial_px - TRUE_DISPARITY_PX) > 5  # 0.3 * sigmoid(~0) starts near 19 px
    assert abs(final_px - TRUE_DISPARITY_PX) < 1.0, (initial_px, final_px)
    assert min(photometric[-5:]) < 0.2 * photometric[0], photometric
