"""Colour maps and panels: known endpoints, ranges, layouts, and clear errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from matplotlib import colormaps

from superdepth import viz


def test_colorize_maps_the_range_onto_the_colour_map_endpoints():
    ramp = torch.linspace(0.0, 1.0, 11).reshape(1, 1, 11)
    image = viz.colorize(ramp, cmap="magma", vmin=0.0, vmax=1.0)
    assert image.shape == (1, 11, 3) and image.dtype == np.uint8
    lo, hi = (np.round(np.array(colormaps["magma"](v)[:3]) * 255).astype(np.uint8) for v in (0.0, 1.0))
    np.testing.assert_array_equal(image[0, 0], lo)
    np.testing.assert_array_equal(image[0, -1], hi)


def test_default_range_clips_outliers_above_the_95th_percentile():
    values = np.concatenate([np.linspace(0, 1, 99), [1000.0]]).reshape(10, 10)
    unit = viz.normalize_range(values)
    assert unit.max() == 1.0 and unit.min() == 0.0
    assert np.count_nonzero(unit == 1.0) >= 2  # the outlier and the top of the ramp share the top colour


def test_image_to_uint8_and_panel_layout_round_trip():
    image = torch.rand(3, 4, 6)
    as_uint8 = viz.image_to_uint8(image)
    assert as_uint8.shape == (4, 6, 3)
    np.testing.assert_allclose(as_uint8 / 255.0, image.permute(1, 2, 0).numpy(), atol=1 / 255)
    panel = viz.stack_panel([as_uint8, viz.colorize(torch.rand(4, 6))])
    assert panel.shape == (8, 6, 3)
    chw = viz.panel_to_chw(panel)
    assert chw.shape == (3, 8, 6) and float(chw.max()) <= 1.0


def test_bad_inputs_name_the_problem():
    with pytest.raises(ValueError, match=r"single-channel map"):
        viz.colorize(torch.rand(3, 4, 5))
    with pytest.raises(ValueError, match="unknown colour map"):
        viz.colorize(torch.rand(4, 5), cmap="no_such_map")
    with pytest.raises(ValueError, match="one width"):
        viz.stack_panel([np.zeros((2, 3, 3), np.uint8), np.zeros((2, 4, 3), np.uint8)])
