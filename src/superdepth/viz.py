"""Colour maps and image panels for loggers and predictions.

Everything here returns ``uint8`` arrays of shape (H, W, 3) (or (3, H, W) tensors for loggers), so the
result can be written with Pillow or handed to TensorBoard unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

__all__ = ["colorize", "normalize_range", "image_to_uint8", "stack_panel", "panel_to_chw"]


def _to_numpy_2d(x: torch.Tensor | np.ndarray, name: str) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().float().cpu().numpy()
    x = np.asarray(x, dtype=np.float64)
    while x.ndim > 2 and x.shape[0] == 1:  # (1, 1, H, W) / (1, H, W) -> (H, W); a 1-pixel-high map stays 2-D
        x = x[0]
    if x.ndim != 2:
        raise ValueError(f"{name}: expected a single-channel map of shape (H, W) (or (1, H, W)), got {x.shape}")
    return x


def normalize_range(
    value: np.ndarray, vmin: float | None = None, vmax: float | None = None, percentile: float = 95.0
) -> np.ndarray:
    """Map ``value`` to [0, 1]. Without ``vmax`` the upper bound is the ``percentile``-th percentile of the
    finite values (monodepth2's display convention: a few bright outliers should not wash out the map)."""
    finite = np.isfinite(value)
    if not finite.any():
        return np.zeros_like(value)
    lo = float(np.min(value[finite])) if vmin is None else float(vmin)
    hi = float(np.percentile(value[finite], percentile)) if vmax is None else float(vmax)
    if hi <= lo:
        hi = lo + 1e-12
    out = (value - lo) / (hi - lo)
    out[~finite] = 0.0
    return np.clip(out, 0.0, 1.0)


def colorize(
    value: torch.Tensor | np.ndarray,
    cmap: str = "magma",
    vmin: float | None = None,
    vmax: float | None = None,
) -> np.ndarray:
    """Colour-map a single-channel map (disparity, error, depth) to ``uint8`` (H, W, 3).

    ``vmin`` / ``vmax`` fix the range (comparable colours across images); left as ``None`` the range is
    per image (minimum to 95th percentile).
    """
    # matplotlib is imported lazily: training and tests that never draw do not pay for it.
    from matplotlib import colormaps

    if cmap not in colormaps:
        raise ValueError(f"unknown colour map {cmap!r}; matplotlib knows e.g. magma, viridis, plasma, inferno")
    unit = normalize_range(_to_numpy_2d(value, "value"), vmin, vmax)
    rgba = colormaps[cmap](unit)
    return (rgba[..., :3] * 255.0 + 0.5).astype(np.uint8)


def image_to_uint8(image: torch.Tensor | np.ndarray) -> np.ndarray:
    """A colour image (3, H, W) or (H, W, 3) with values in [0, 1] to ``uint8`` (H, W, 3)."""
    if isinstance(image, torch.Tensor):
        image = image.detach().float().cpu().numpy()
    image = np.asarray(image)
    if image.ndim != 3:
        raise ValueError(f"image: expected (3, H, W) or (H, W, 3), got {image.shape}")
    if image.shape[0] == 3 and image.shape[-1] != 3:
        image = np.transpose(image, (1, 2, 0))
    if image.shape[-1] != 3:
        raise ValueError(f"image: expected 3 colour channels, got {image.shape}")
    return (np.clip(image, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def stack_panel(tiles: Sequence[np.ndarray]) -> np.ndarray:
    """Stack ``uint8`` (H, W, 3) tiles of equal width vertically into one panel."""
    if not tiles:
        raise ValueError("stack_panel: no tiles given")
    widths = {t.shape[1] for t in tiles}
    if len(widths) != 1:
        raise ValueError(f"stack_panel: tiles must share one width, got widths {sorted(widths)}")
    return np.concatenate(list(tiles), axis=0)


def panel_to_chw(panel: np.ndarray) -> torch.Tensor:
    """``uint8`` (H, W, 3) to a float (3, H, W) tensor in [0, 1], the layout TensorBoard's add_image takes."""
    return torch.from_numpy(np.ascontiguousarray(panel)).permute(2, 0, 1).float() / 255.0
