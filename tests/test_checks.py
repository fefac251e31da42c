"""superdepth.checks: the shared argument checks, and that the modules which use them agree."""

from __future__ import annotations

import math

import pytest
import torch

from superdepth.checks import (
    check_image,
    check_int,
    check_number,
    check_same_shape,
    check_shape,
    check_size_multiple,
    nearest_valid_size,
)
from superdepth.config import check_resolution
from superdepth.errors import ConfigError
from superdepth.networks.dispnet import DispNet


def test_shapes_with_fixed_sizes_wildcards_and_leading_dimensions():
    x = torch.zeros(2, 3, 4, 5)
    assert check_shape(x, "x", ("B", 3, "H", "W")) is x
    assert check_shape(x, "x", ("...", 4, 5)) is x and check_shape(x, "x", ("...", 2, 3, 4, 5)) is x
    with pytest.raises(ValueError, match=r"^x must have shape \(B, 1, H, W\), got \(2, 3, 4, 5\)$"):
        check_shape(x, "x", ("B", 1, "H", "W"))
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 3, 3\)"):
        check_shape(x, "x", ("...", 3, 3))
    with pytest.raises(ValueError, match=r"must have shape \(\.\.\., 1, 2, 3, 4, 5\)"):
        check_shape(x, "x", ("...", 1, 2, 3, 4, 5))  # more fixed dimensions than the tensor has
    with pytest.raises(ValueError, match=r"v must have shape \(N,\)"):
        check_shape(x, "v", ("N",))
    with pytest.raises(TypeError, match="x must be a torch.Tensor, got list"):
        check_shape([1.0], "x", ("N",))
    with pytest.raises(TypeError, match="floating-point"):
        check_image(torch.zeros(1, 3, 2, 2, dtype=torch.uint8), "image", floating=True)
    with pytest.raises(ValueError, match="a and b must have the same shape, got"):
        check_same_shape(x, x[:1], ("a", "b"))


@pytest.mark.parametrize(
    "value, kwargs, error",
    [
        (True, {}, TypeError),
        ("1", {}, TypeError),
        (math.nan, {}, ValueError),
        (math.inf, {"minimum": 0.0}, ValueError),
        (-0.1, {"minimum": 0.0}, ValueError),
        (1.5, {"minimum": 0.0, "maximum": 1.0}, ValueError),
        (0.0, {"positive": True}, ValueError),
    ],
)
def test_numbers_are_refused_with_the_right_error(value, kwargs, error):
    with pytest.raises(error, match="^w must (be|lie in)"):
        check_number(value, "w", **kwargs)


def test_numbers_and_ints_that_pass_come_back_typed():
    assert check_number(1, "w", minimum=0.0, maximum=1.0) == 1.0 and isinstance(check_number(1, "w"), float)
    assert check_int(4, "n", minimum=1) == 4
    with pytest.raises(TypeError, match=r"n must be an int, got bool \(True\)"):
        check_int(True, "n")
    with pytest.raises(ValueError, match="n must be >= 2, got 1"):
        check_int(1, "n", minimum=2)


def test_nearest_valid_size_rounds_ties_up_and_never_below_one_multiple():
    assert nearest_valid_size(50, 100) == (64, 96)
    assert nearest_valid_size(80, 16) == (96, 32)  # 80 = 2.5 x 32: up, as 48 = 1.5 x 32 is
    assert nearest_valid_size(48, 112) == (64, 128)
    with pytest.raises(ValueError, match=r"resolution: 80x48 is not a multiple of 32 in width and height; .* 96x64"):
        check_size_multiple(48, 80, "resolution")
    check_size_multiple(64, 128, "resolution")


@pytest.mark.parametrize("width, height", [(80, 64), (100, 50), (208, 48), (33, 80)])
def test_the_config_check_and_dispnet_name_the_same_nearest_size(width, height):
    # Both once had their own rounding: Python's round() (half to even) in the config check, half up in DispNet,
    # so 80 px was "nearest 64" in one message and "nearest 96" in the other.
    with pytest.raises(ConfigError) as config_error:
        check_resolution(width, height)
    net = DispNet(width_multiplier=0.125)
    with pytest.raises(ValueError) as net_error:
        net(torch.zeros(1, 3, height, width))
    valid_h, valid_w = nearest_valid_size(height, width)
    assert f"nearest valid size is {valid_w}x{valid_h}" in str(config_error.value)
    assert f"nearest valid size is {valid_w}x{valid_h} (WxH)" in str(net_error.value)
