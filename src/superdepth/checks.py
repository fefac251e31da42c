"""The argument checks every module shares: tensors and their shapes, images, matrices, numbers, sizes.

One place, as kornia keeps its ``core/check.py``: the geometry, losses and networks call these, so that a wrong
argument gets the same kind of message everywhere, ``<name> must have shape (B, 3, H, W), got (2, 4, 8)``:
``TypeError`` for a wrong type, ``ValueError`` for a wrong shape or value. Shapes are written as tuples whose
entries are ints (that size exactly), strings (any size; the letter is only the name in the message) or a leading
``"..."`` (any number of leading dimensions).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

__all__ = [
    "SIZE_MULTIPLE",
    "check_image",
    "check_int",
    "check_number",
    "check_same_shape",
    "check_shape",
    "check_size_multiple",
    "check_tensor",
    "describe_shape",
    "nearest_valid_size",
]

# DispNet halves the resolution five times before its stride-32 skip: height and width are multiples of this.
SIZE_MULTIPLE = 32

Shape = Sequence[int | str]


def describe_shape(shape: Shape) -> str:
    """``("B", 3, "H", "W")`` -> ``"(B, 3, H, W)"``; a one-entry shape as ``"(N,)"``."""
    parts = [str(s) for s in shape]
    return f"({parts[0]},)" if len(parts) == 1 else f"({', '.join(parts)})"


def check_tensor(value: object, name: str) -> torch.Tensor:
    """``value`` if it is a tensor, else ``TypeError`` naming ``name``."""
    if not isinstance(value, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(value).__name__}")
    return value


def _matches(actual: tuple[int, ...], shape: Shape) -> bool:
    if shape and shape[0] == "...":
        fixed = list(shape[1:])
        if len(actual) < len(fixed):
            return False
        actual = actual[len(actual) - len(fixed) :]
        shape = fixed
    if len(actual) != len(shape):
        return False
    return all(isinstance(want, str) or got == want for got, want in zip(actual, shape))


def check_shape(value: object, name: str, shape: Shape, *, floating: bool = False) -> torch.Tensor:
    """``value`` if it is a tensor of ``shape`` (and floating point where asked), else a ``TypeError`` /
    ``ValueError`` naming ``name`` and the expected shape."""
    tensor = check_tensor(value, name)
    if not _matches(tuple(tensor.shape), shape):
        raise ValueError(f"{name} must have shape {describe_shape(shape)}, got {tuple(tensor.shape)}")
    if floating and not tensor.is_floating_point():
        raise TypeError(f"{name} must be a floating-point tensor, got {tensor.dtype}")
    return tensor


def check_image(value: object, name: str, channels: int | None = None, *, floating: bool = False) -> torch.Tensor:
    """A ``(B, C, H, W)`` batch of images (``C == channels`` where given)."""
    return check_shape(value, name, ("B", channels if channels is not None else "C", "H", "W"), floating=floating)


def check_same_shape(a: torch.Tensor, b: torch.Tensor, names: tuple[str, str], what: str = "") -> None:
    """``ValueError`` naming both unless ``a`` and ``b`` have one shape (``what``: e.g. ``" (B, C, H, W)"``)."""
    if a.shape != b.shape:
        raise ValueError(
            f"{names[0]} and {names[1]} must have the same shape{what}, got {tuple(a.shape)} and {tuple(b.shape)}"
        )


def check_int(value: object, name: str, minimum: int | None = None) -> int:
    """An int (not a bool: ``True`` as a count is always a mistake), at least ``minimum`` where given."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} ({value!r})")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def check_number(
    value: object,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
    expected: str = "a number",
) -> float:
    """A finite int or float (not a bool) in ``[minimum, maximum]``, > 0 with ``positive``; returned as float.

    ``expected`` names what is wanted in the ``TypeError``, e.g. ``"a float in [0, 1]"``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be {expected}, got {type(value).__name__}")
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {value}")
    if minimum is not None and maximum is not None and not minimum <= number <= maximum:
        raise ValueError(f"{name} must lie in [{minimum:g}, {maximum:g}], got {value}")
    if minimum is not None and number < minimum:
        raise ValueError(f"{name} must be {'non-negative' if minimum == 0 else f'>= {minimum:g}'}, got {value}")
    if maximum is not None and number > maximum:
        raise ValueError(f"{name} must be <= {maximum:g}, got {value}")
    if positive and number <= 0:
        raise ValueError(f"{name} must be positive, got {value}")
    return number


def nearest_valid_size(height: int, width: int, multiple: int = SIZE_MULTIPLE) -> tuple[int, int]:
    """The nearest ``(height, width)`` that are both positive multiples of ``multiple`` (ties round up)."""
    return tuple(max(multiple, ((n + multiple // 2) // multiple) * multiple) for n in (height, width))  # type: ignore[return-value]


def check_size_multiple(height: int, width: int, where: str, multiple: int = SIZE_MULTIPLE) -> None:
    """``ValueError`` unless ``height`` and ``width`` are positive multiples of ``multiple``: names ``where``, the
    dimensions at fault and the nearest valid size (``WxH``)."""
    bad = [label for label, v in (("width", width), ("height", height)) if v <= 0 or v % multiple]
    if bad:
        valid_h, valid_w = nearest_valid_size(height, width, multiple)
        raise ValueError(
            f"{where}: {width}x{height} is not a multiple of {multiple} in {' and '.join(bad)}; "
            f"the nearest valid size is {valid_w}x{valid_h}"
        )
