"""DispNet: output shapes for every up-sampler, the size contract, and the disparity-branch wiring."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torch import nn

from superdepth.networks.dispnet import DispNet, nearest_valid_size
from superdepth.networks.flip import FlipAugmentation
from superdepth.networks.upsamplers import UPSAMPLERS, ResizeConv, SubPixel

SIZES = [(128, 64), (192, 64), (320, 96)]  # (W, H); 320x96 is not a multiple of 128
TINY = 0.25  # width multiplier: the same topology at a sixteenth of the compute


@pytest.mark.parametrize("upsampler", sorted(UPSAMPLERS))
@pytest.mark.parametrize("resolution", ["full", "native"])
def test_output_shapes_for_every_disparity_upsampler(upsampler: str, resolution: str) -> None:
    net = DispNet(disp_upsampler=upsampler, disp_resolution=resolution, width_multiplier=TINY)
    for width, height in SIZES:
        with torch.no_grad():
            disparities = net(torch.rand(2, 3, height, width))
        assert len(disparities) == 4
        for i, disp in enumerate(disparities):
            scale = 1 if resolution == "full" else 2**i
            assert disp.shape == (2, 1, height // scale, width // scale)
            assert disp.min() > 0 and disp.max() < 0.3


@pytest.mark.parametrize("upsampler", sorted(UPSAMPLERS))
def test_output_shapes_for_every_decoder_upsampler(upsampler: str) -> None:
    # 320x96 makes the deepest levels odd-sized (2x5 at stride 64, 1x3 at 128): skips are matched by size.
    net = DispNet(decoder_upsampler=upsampler, disp_upsampler="subpixel", width_multiplier=TINY)
    with torch.no_grad():
        disparities = net(torch.rand(1, 3, 96, 320))
    assert [tuple(d.shape) for d in disparities] == [(1, 1, 96, 320)] * 4


def test_paper_width_network_runs() -> None:
    net = DispNet(disp_upsampler="subpixel")
    assert 31e6 < sum(p.numel() for p in net.parameters()) < 32.5e6
    with torch.no_grad():
        disparities = net(torch.rand(1, 3, 64, 128))
    assert [tuple(d.shape) for d in disparities] == [(1, 1, 64, 128)] * 4


def test_stride_in_second_convolution_variant() -> None:
    net = DispNet(width_multiplier=TINY, stride_first=False)
    assert net.encoder[0][0][0].stride == (1, 1) and net.encoder[0][1][0].stride == (2, 2)
    with torch.no_grad():
        assert net(torch.rand(1, 3, 96, 320))[3].shape == (1, 1, 96, 320)


def test_invalid_size_names_the_nearest_valid_one() -> None:
    net = DispNet(width_multiplier=TINY)
    with pytest.raises(ValueError, match=r"multiples of 32.*100x50.*nearest valid size is 96x64"):
        net(torch.rand(1, 3, 50, 100))
    assert nearest_valid_size(50, 100) == (64, 96)
    assert nearest_valid_size(10, 33) == (32, 32)


def test_wrong_channel_count_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\).*\(1, 1, 64, 128\)"):
        DispNet(width_multiplier=TINY)(torch.rand(1, 1, 64, 128))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"disp_resolution": "half"}, "disp_resolution"),
        ({"num_scales": 5}, "num_scales"),
        ({"max_disparity": 0.0}, "max_disparity"),
        ({"disp_upsampler": "nearest"}, "unknown upsampler"),
    ],
)
def test_bad_configuration_is_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        DispNet(width_multiplier=TINY, **kwargs)


def _branch_convs(branch: nn.Module) -> list[nn.Conv2d]:
    return [m for m in branch.modules() if isinstance(m, nn.Conv2d)]


@pytest.mark.parametrize("width_multiplier", [1.0, TINY])
def test_subpixel_config_puts_espcn_branch_at_every_scale(width_multiplier: float) -> None:
    net = DispNet(disp_upsampler="subpixel", width_multiplier=width_multiplier)
    branches = net.finest_first_branches
    assert len(branches) == 4
    for i, branch in enumerate(branches):
        scale = 2**i  # full resolution: stride-2**i features are super-resolved by 2**i
        assert isinstance(branch.upsampler, SubPixel)
        assert [c.out_channels for c in _branch_convs(branch)] == [32, 32, 32, 16, scale**2]
        modules = list(branch.modules())
        shuffles = [m for m in modules if isinstance(m, nn.PixelShuffle)]
        assert len(shuffles) == 1 and shuffles[0].upscale_factor == scale
        # The pixel shuffle comes after the last convolution.
        assert modules.index(shuffles[0]) > modules.index(_branch_convs(branch)[-1])
    # Only the disparity branches change: the feature decoder stays resize-convolution.
    assert all(isinstance(m, ResizeConv) for m in net.decoder_upsamplers)


def test_resize_conv_config_has_no_pixel_shuffle_and_reduces_to_godard_get_disp() -> None:
    net = DispNet(disp_upsampler="resize_conv", width_multiplier=TINY)
    assert not any(isinstance(m, nn.PixelShuffle) for m in net.modules())
    native = DispNet(disp_upsampler="resize_conv", disp_resolution="native", width_multiplier=TINY)
    for branch in native.finest_first_branches:
        (conv,) = _branch_convs(branch)  # get_disp: one 3x3 convolution to one channel, then 0.3 sigmoid
        assert conv.kernel_size == (3, 3) and conv.out_channels == 1
        assert branch.upsampler.scale_factor == 1


def test_disparity_branch_upsampler_factors() -> None:
    assert DispNet(width_multiplier=TINY).disp_scale_factors == (1, 2, 4, 8)
    assert DispNet(width_multiplier=TINY, disp_resolution="native").disp_scale_factors == (1, 1, 1, 1)
    net = DispNet(width_multiplier=TINY, num_scales=2)
    assert len(net(torch.rand(1, 3, 64, 128))) == 2


def test_max_disparity_bounds_the_output() -> None:
    net = DispNet(width_multiplier=TINY, max_disparity=0.05)
    with torch.no_grad():
        for branch in net.disp_branches:
            branch.upsampler.conv.bias.fill_(50.0)  # saturate the sigmoid
        disparities = net(torch.rand(1, 3, 64, 128))
    torch.testing.assert_close(disparities[0], torch.full_like(disparities[0], 0.05))


def test_every_parameter_receives_a_gradient() -> None:
    # Catches dead wiring: a branch, skip or fed-forward disparity that does not reach the outputs.
    net = DispNet(disp_upsampler="subpixel", width_multiplier=TINY)
    disparities = net(torch.rand(1, 3, 64, 128))
    sum(d.mean() for d in disparities).backward()
    missing = [name for name, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not missing


def test_coarser_disparity_feeds_the_next_level() -> None:
    # The coarsest disparity must influence the finer scales (Godard's udisp concatenation).
    net = DispNet(disp_upsampler="resize_conv", width_multiplier=TINY)
    image = torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        reference = net(image)
        net.finest_first_branches[3].upsampler.conv.bias.add_(3.0)
        changed = net(image)
    assert not torch.allclose(reference[0], changed[0])
    assert not torch.allclose(reference[3], changed[3])


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("upsampler", sorted(UPSAMPLERS))
def test_traced_onnx_export_matches_eager(upsampler: str, tmp_path: Path) -> None:
    # Sizes must not be read from tensors where they become graph inputs (export failed that way once).
    ort = pytest.importorskip("onnxruntime")
    net = FlipAugmentation(DispNet(disp_upsampler=upsampler, width_multiplier=0.125)).eval()
    image = torch.rand(1, 3, 64, 128)
    path = tmp_path / "dispnet.onnx"
    torch.onnx.export(net, (image,), str(path), dynamo=False, opset_version=17)
    session = ort.InferenceSession(str(path))
    outputs = session.run(None, {session.get_inputs()[0].name: image.numpy()})
    with torch.no_grad():
        expected = net(image)
    assert len(outputs) == 4
    for got, want in zip(outputs, expected):
        torch.testing.assert_close(torch.from_numpy(got), want, atol=1e-5, rtol=1e-4)


def test_initial_disparity_shifts_the_branch_logit():
    from superdepth.networks.dispnet import DisparityBranch

    class Zeros(torch.nn.Module):
        def forward(self, x):
            return torch.zeros_like(x[:, :1])

    features = torch.randn(2, 4, 3, 5)
    assert torch.allclose(DisparityBranch(Zeros(), 0.3)(features), torch.full((2, 1, 3, 5), 0.15))
    assert torch.allclose(
        DisparityBranch(Zeros(), 0.3, initial_disparity=0.02)(features), torch.full((2, 1, 3, 5), 0.02)
    )
    with pytest.raises(ValueError, match="initial_disparity"):
        DisparityBranch(Zeros(), 0.3, initial_disparity=0.3)
    net = DispNet(disp_upsampler="subpixel", width_multiplier=0.25, initial_disparity=0.02)
    with torch.no_grad():
        finest = net(torch.rand(1, 3, 64, 128))[0]
    assert 0.005 < float(finest.mean()) < 0.06


@pytest.mark.parametrize("upsampler", ["subpixel", "resize_conv"])
def test_disparities_leave_bfloat16_autocast_in_float32_with_fine_steps(upsampler: str) -> None:
    # A bfloat16 sigmoid output would hold d ~ 0.1-0.3 in steps of 2**-11 to 2**-9 of the width (0.5-2 px at
    # 1024 px); the branch computes its sigmoid in float32, so its values are not on that grid.
    torch.manual_seed(0)
    net = DispNet(disp_upsampler=upsampler, width_multiplier=TINY, max_disparity=0.3)
    with torch.no_grad():
        for branch in net.disp_branches:
            branch.logit_offset = 0.0  # d around 0.15: bfloat16 steps of 2**-10
        with torch.autocast("cpu", dtype=torch.bfloat16):
            disparities = net(torch.rand(2, 3, 64, 128))
    for disparity in disparities:
        assert disparity.dtype == torch.float32
        on_bf16_grid = (disparity == disparity.to(torch.bfloat16).float()).float().mean().item()
        assert on_bf16_grid < 0.2, on_bf16_grid


@pytest.mark.parametrize("resolution", ["full", "native"])
def test_channels_last_decoder_levels_stay_channels_last_with_the_fed_disparity(resolution: str) -> None:
    """A one-channel fed disparity with NCHW strides made torch.cat return NCHW, which each decoder convolution
    then converted back: every level's input must be channels_last when the network is."""
    net = DispNet("subpixel", disp_resolution=resolution, width_multiplier=TINY).to(memory_format=torch.channels_last)
    layouts = []
    for conv in net.decoder_convs:
        conv.register_forward_pre_hook(lambda module, args: layouts.append(args[0].stride(1) == 1))
    image = torch.rand(2, 3, 64, 128).contiguous(memory_format=torch.channels_last)
    channels_last = net(image)
    assert layouts == [True] * len(net.decoder_convs)
    reference = DispNet("subpixel", disp_resolution=resolution, width_multiplier=TINY)
    reference.load_state_dict(net.state_dict())
    for got, want in zip(channels_last, reference(image.contiguous()), strict=True):
        torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)


def test_the_decoder_elu_is_in_place_only_on_an_up_sampler_output_that_is_new() -> None:
    def upsample_then_sigmoid(c_in: int, c_out: int, s: int) -> nn.Module:
        # A factory's module whose own backward reads its output (sigmoid's): an in-place ELU on it would break it.
        return nn.Sequential(nn.Upsample(scale_factor=s), nn.Conv2d(c_in, c_out, 1), nn.Sigmoid())

    torch.manual_seed(0)
    image = torch.rand(1, 3, 64, 64)
    net = DispNet("resize_conv", decoder_upsampler=upsample_then_sigmoid, width_multiplier=TINY)
    assert all(not getattr(u, "output_is_new", False) for u in net.decoder_upsamplers)
    sum(d.mean() for d in net(image)).backward()  # an in-place ELU here would fail autograd's version check
    assert all(u.output_is_new for u in DispNet("subpixel", width_multiplier=TINY).decoder_upsamplers)
    assert all(cls(4, 4, 2).output_is_new for cls in UPSAMPLERS.values())
    assert not UPSAMPLERS["bilinear"](4, 4, 1).output_is_new
