"""Up-samplers: the shared interface, known answers, and the checkerboard properties."""

from __future__ import annotations

import functools

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from superdepth.networks.upsamplers import (
    UPSAMPLERS,
    Bilinear,
    Deconv,
    ResizeConv,
    SubPixel,
    build_upsampler,
    deconv_geometry,
    icnr_,
    upsampler_factory,
)

SCALES = (1, 2, 3, 4, 8)


@pytest.mark.parametrize("name", sorted(UPSAMPLERS))
@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize(("in_channels", "out_channels"), [(5, 3), (2, 7), (4, 4)])
def test_output_shape(name: str, scale: int, in_channels: int, out_channels: int) -> None:
    module = UPSAMPLERS[name](in_channels, out_channels, scale)
    out = module(torch.rand(2, in_channels, 5, 7))
    assert out.shape == (2, out_channels, 5 * scale, 7 * scale)


@pytest.mark.parametrize("name", sorted(UPSAMPLERS))
def test_wrong_input_channels_is_a_clear_error(name: str) -> None:
    module = UPSAMPLERS[name](4, 1, 2)
    with pytest.raises(ValueError, match=r"\(B, 4, h, w\).*\(1, 3, 8, 8\)"):
        module(torch.rand(1, 3, 8, 8))


@pytest.mark.parametrize("bad", [0, -2, 1.5, True, "2"])
def test_bad_scale_factor_is_rejected(bad: object) -> None:
    with pytest.raises((TypeError, ValueError), match="scale_factor"):
        ResizeConv(3, 3, bad)  # type: ignore[arg-type]


def test_resize_conv_with_identity_kernel_is_nearest_upsampling() -> None:
    module = ResizeConv(1, 1, 3, kernel_size=1)
    with torch.no_grad():
        module.conv.weight.fill_(1.0)
        module.conv.bias.zero_()
    x = torch.rand(2, 1, 4, 6)
    expected = x.repeat_interleave(3, dim=-1).repeat_interleave(3, dim=-2)
    torch.testing.assert_close(module(x), expected)


def test_deconv_geometry_makes_kernel_a_multiple_of_stride() -> None:
    assert deconv_geometry(2) == (4, 1)
    assert deconv_geometry(1) == (3, 1)
    for s in SCALES:
        kernel, padding = deconv_geometry(s)
        assert kernel % s == 0 and (kernel - s) == 2 * padding


def _interior_is_constant(out: torch.Tensor, margin: int) -> bool:
    interior = out[..., margin:-margin, margin:-margin]
    return bool(torch.allclose(interior, interior.flatten()[0].expand_as(interior), atol=1e-5, rtol=0))


@pytest.mark.parametrize("scale", [2, 3, 4])
def test_deconv_covers_every_output_pixel_evenly(scale: int) -> None:
    # With all-one weights a constant input shows the tap count per output pixel; it must not vary.
    module = Deconv(1, 1, scale)
    with torch.no_grad():
        module.deconv.weight.fill_(1.0)
        module.deconv.bias.zero_()
    out = module(torch.ones(1, 1, 8, 8))
    assert _interior_is_constant(out, 2 * scale)
    # The classic kernel 3, stride 2 transposed convolution fails the same check (the checkerboard).
    uneven = nn.ConvTranspose2d(1, 1, 3, stride=2, padding=1, output_padding=1, bias=False)
    nn.init.ones_(uneven.weight)
    assert not _interior_is_constant(uneven(torch.ones(1, 1, 8, 8)), 4)


def test_bilinear_without_projection_is_plain_interpolation() -> None:
    module = Bilinear(3, 3, 4)
    assert not list(module.parameters())
    x = torch.rand(2, 3, 5, 6)
    expected = F.interpolate(x, scale_factor=4, mode="bilinear", align_corners=False)
    torch.testing.assert_close(module(x), expected)
    assert torch.allclose(module(torch.full((1, 3, 4, 4), 0.7)), torch.tensor(0.7))


@pytest.mark.parametrize(("in_channels", "out_channels"), [(8, 2), (2, 8)])
def test_bilinear_projection_commutes_with_interpolation(in_channels: int, out_channels: int) -> None:
    # Whichever order the module picks, it must equal "interpolate, then 1x1 convolution".
    module = Bilinear(in_channels, out_channels, 3)
    x = torch.rand(2, in_channels, 5, 4)
    reference = module.project(F.interpolate(x, size=(15, 12), mode="bilinear", align_corners=False))
    torch.testing.assert_close(module(x), reference, atol=1e-6, rtol=1e-5)


def test_subpixel_layer_sequence() -> None:
    module = SubPixel(24, 1, 4)
    convs = [m for m in module.modules() if isinstance(m, nn.Conv2d)]
    assert [c.out_channels for c in convs] == [32, 32, 32, 16, 16]
    assert all(c.kernel_size == (3, 3) and c.stride == (1, 1) for c in convs)
    assert sum(isinstance(m, nn.ReLU) for m in module.modules()) == 4
    assert isinstance(module.shuffle, nn.PixelShuffle) and module.shuffle.upscale_factor == 4
    assert list(module.children())[-1] is module.shuffle


def test_subpixel_hidden_channels_are_configurable() -> None:
    module = SubPixel(8, 2, 3, hidden_channels=[12, 6])
    convs = [m for m in module.modules() if isinstance(m, nn.Conv2d)]
    assert [c.out_channels for c in convs] == [12, 6, 2 * 9]
    assert module(torch.rand(1, 8, 4, 4)).shape == (1, 2, 12, 12)


@pytest.mark.parametrize("scale", [2, 3, 4])
def test_subpixel_icnr_has_no_checkerboard_on_constant_input(scale: int) -> None:
    constant = torch.full((1, 8, 16, 16), 0.6)
    margin = 5 * scale  # five zero-padded 3x3 convolutions at low resolution
    with torch.no_grad():
        assert _interior_is_constant(SubPixel(8, 1, scale, icnr=True)(constant), margin)
        without = SubPixel(8, 1, scale, icnr=False)(constant)
    interior = without[..., margin:-margin, margin:-margin]
    assert interior.std() > 1e-3  # the periodic pattern ICNR removes


def test_subpixel_icnr_output_is_nearest_upsampling_of_a_low_resolution_map() -> None:
    # The ICNR property for any input: every s x s block of the initial output is one value.
    scale = 3
    with torch.no_grad():
        out = SubPixel(4, 2, scale)(torch.rand(2, 4, 6, 5))
    low = out[..., ::scale, ::scale]
    expected = low.repeat_interleave(scale, dim=-1).repeat_interleave(scale, dim=-2)
    torch.testing.assert_close(out, expected, atol=0, rtol=0)


def test_icnr_rejects_incompatible_weight() -> None:
    with pytest.raises(ValueError, match=r"\(out \* 4, in, k, k\)"):
        icnr_(torch.empty(6, 3, 3, 3), 2)


def test_factories_by_name_class_and_partial() -> None:
    assert upsampler_factory("subpixel") is SubPixel
    bound = upsampler_factory("subpixel", hidden_channels=[8])
    assert bound(4, 1, 2).hidden_channels == (8,)
    partial = functools.partial(SubPixel, hidden_channels=(5,))
    assert build_upsampler(partial, 4, 1, 2).hidden_channels == (5,)
    assert isinstance(build_upsampler("deconv", 4, 1, 2), Deconv)
    with pytest.raises(ValueError, match="unknown upsampler 'pixelshuffle'.*subpixel"):
        upsampler_factory("pixelshuffle")
    with pytest.raises(TypeError, match="callable"):
        upsampler_factory(3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="returned int"):
        build_upsampler(lambda i, o, s: 3, 4, 1, 2)  # type: ignore[arg-type,return-value]
