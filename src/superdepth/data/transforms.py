"""Sample transforms: resize with intrinsics, mirror / flip-with-swap, Godard-2017 colour augmentation.

A *sample* is a dict as produced by the KITTI datasets (see ``superdepth.data.datamodule`` for the keys):
``image`` / ``stereo`` ``(3, H, W)``, optional ``context`` / ``context_stereo`` ``(N, 3, H, W)``, ``K`` ``(3, 3)``,
``baseline`` ``()``, ``disparity_offset`` ``()`` (``(cx_right - cx_left) / W``), optional ``context_pose``
``(N, 4, 4)`` (target -> context camera), ``pose`` ``(4, 4)`` (target camera -> world), ``gt_depth``
``(1, H_raw, W_raw)``, and the identifiers ``camera`` / ``mirrored``.

Stereo samples are kept *canonical*: ``stereo`` is the camera to the right of ``image`` (in image space), so
``image(x) ~ stereo(x - d * W)`` with the target's disparity ``d`` (``stereo_warp(..., "right_to_left")``) for
every sample, flipped or not. Mirroring alone breaks that (the partner ends up on the left); mirroring and
swapping the two roles restores it, which is why the training flip is always a flip-with-swap.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch
from PIL import Image
from torch import nn

from superdepth.checks import check_image
from superdepth.geometry.camera import scale_intrinsics

__all__ = [
    "ColourAugmentation",
    "flip_with_swap",
    "image_to_tensor",
    "image_to_uint8",
    "mirror_sample",
    "RESIZE_FILTER",
    "resize_image",
    "resize_to_uint8",
    "resize_view",
    "resized_intrinsics",
    "swap_stereo",
    "uint8_to_float",
]

IMAGE_KEYS = ("image", "stereo", "context", "context_stereo")
# The one resize filter of the loaders. The on-disk resized cache (superdepth.data.resized_cache) records its name
# and Pillow's version, so that a change of either re-makes the cached images instead of serving ones resized the
# old way; any other change to how a view is decoded or resized must raise that module's FORMAT_VERSION.
RESIZE_FILTER = Image.Resampling.BILINEAR
SWAP_PAIRS = (("image", "stereo"), ("context", "context_stereo"))


def image_to_uint8(image: Image.Image) -> torch.Tensor:
    """``(3, H, W)`` uint8 from an RGB PIL image."""
    array = np.asarray(image.convert("RGB"), dtype=np.uint8)
    return torch.from_numpy(array.copy()).permute(2, 0, 1).contiguous()


def image_to_tensor(image: Image.Image) -> torch.Tensor:
    """``(3, H, W)`` float32 in [0, 1] from an RGB PIL image."""
    return uint8_to_float(image_to_uint8(image))


def uint8_to_float(view: torch.Tensor) -> torch.Tensor:
    """``(..., H, W)`` uint8 -> float32 in [0, 1] (``value / 255``), as every image of a sample is made."""
    return view.float().div_(255.0)


def resize_to_uint8(image: Image.Image, width: int, height: int) -> torch.Tensor:
    """``(3, height, width)`` uint8: the RGB image resized with :data:`RESIZE_FILTER` (unchanged at that size)."""
    if width <= 0 or height <= 0:
        raise ValueError(f"width and height must be positive, got {width} x {height}")
    if image.size != (width, height):
        image = image.resize((width, height), resample=RESIZE_FILTER)
    return image_to_uint8(image)


def resized_intrinsics(K: np.ndarray, size: tuple[int, int], width: int, height: int) -> torch.Tensor:
    """``(3, 3)`` float32 intrinsics at ``width x height`` of ``K`` ``(3, 3)``, valid at ``size`` = (width, height)
    in pixels (:func:`superdepth.geometry.camera.scale_intrinsics`)."""
    scale_x, scale_y = width / size[0], height / size[1]
    return scale_intrinsics(torch.as_tensor(K, dtype=torch.float64).reshape(1, 3, 3), scale_x, scale_y)[0].float()


def resize_view(image: Image.Image, K: np.ndarray, width: int, height: int) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`resize_image` with the image kept as ``(3, height, width)`` uint8 (what a view cache holds)."""
    view = resize_to_uint8(image, width, height)
    return view, resized_intrinsics(K, image.size, width, height)


def resize_image(image: Image.Image, K: np.ndarray, width: int, height: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Resize an image to ``width x height`` and rescale its intrinsics to match.

    PIL's bilinear resize maps pixel centres as ``u' = (u + 0.5) * W'/W - 0.5``, the project's convention, so the
    intrinsics follow :func:`superdepth.geometry.camera.scale_intrinsics` and a projected 3-D point stays on the
    same relative pixel. (PIL rather than ``F.interpolate``: it resizes the decoded uint8 image directly and
    antialiases when shrinking, at a fraction of the cost in a loader worker.)

    Args:
        image: RGB image of any size.
        K: ``(3, 3)`` intrinsics at the image's size, pixels.
        width, height: target size, pixels.

    Returns:
        ``(3, height, width)`` float32 image in [0, 1] and ``(3, 3)`` float32 intrinsics at the new size.
    """
    view, K_new = resize_view(image, K, width, height)
    return uint8_to_float(view), K_new


def _translation(offset: torch.Tensor) -> torch.Tensor:
    out = torch.eye(4, dtype=offset.dtype)
    out[:3, 3] = offset
    return out


def mirror_sample(sample: Mapping[str, object]) -> dict[str, object]:
    """Mirror every view of a sample horizontally, without swapping roles.

    Images and ``gt_depth`` are flipped along W; ``cx -> W - 1 - cx`` (and the skew changes sign); poses are
    conjugated by ``M = diag(-1, 1, 1, 1)`` because the mirrored scene is the original seen through a camera
    whose x axis is reversed. ``mirrored`` toggles. The partner camera ends up on the target's left: apply
    :func:`swap_stereo` next (see :func:`flip_with_swap`) unless it started on the left.
    """
    out = dict(sample)
    width = sample["image"].shape[-1]
    for key in IMAGE_KEYS + ("gt_depth",):
        if key in out:
            out[key] = out[key].flip(-1)
    K = sample["K"]
    flip_u = torch.tensor([[-1.0, 0.0, width - 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], dtype=K.dtype)
    out["K"] = flip_u @ K @ torch.diag(torch.tensor([-1.0, 1.0, 1.0], dtype=K.dtype))
    for key in ("context_pose", "pose"):
        if key in out:
            M = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0], dtype=out[key].dtype))
            out[key] = M @ out[key] @ M
    if "mirrored" in out:
        out["mirrored"] = ~torch.as_tensor(out["mirrored"], dtype=torch.bool)
    return out


def swap_stereo(sample: Mapping[str, object], partner_offset_x: float) -> dict[str, object]:
    """Swap the roles of target and stereo partner (and of their context frames).

    Args:
        sample: a sample with ``stereo`` (and ``context_stereo`` if it has ``context``).
        partner_offset_x: x of the partner camera's centre in the target camera frame, metres (``+baseline``
            for a canonical sample, ``-baseline`` after :func:`mirror_sample`).

    Returns:
        The sample seen from the partner camera: poses are re-expressed in the partner's frame, ``K`` becomes the
        partner's (its principal point ``disparity_offset * W`` px to the target's right when the partner is on
        the right, to its left when it is on the left), ``camera`` switches between 2 and 3.

    Raises:
        ValueError: the sample has ``gt_depth`` (ground truth exists for the original target only) or
            ``context`` without ``context_stereo``.
    """
    if "gt_depth" in sample:
        raise ValueError("swap_stereo: the sample has gt_depth, which belongs to the original target camera only")
    if "context" in sample and "context_stereo" not in sample:
        raise ValueError("swap_stereo: a sample with 'context' needs 'context_stereo' to swap roles")
    out = dict(sample)
    for a, b in SWAP_PAIRS:
        if a in sample:
            out[a], out[b] = sample[b], sample[a]
    offset = torch.tensor([partner_offset_x, 0.0, 0.0], dtype=torch.float64)
    partner_to_target = _translation(offset)
    target_to_partner = _translation(-offset)
    if "context_pose" in out:
        pose = out["context_pose"]
        out["context_pose"] = target_to_partner.to(pose.dtype) @ pose @ partner_to_target.to(pose.dtype)
    if "pose" in out:
        out["pose"] = out["pose"] @ partner_to_target.to(out["pose"].dtype)
    if "camera" in out:
        out["camera"] = 5 - torch.as_tensor(out["camera"])
    offset = float(torch.as_tensor(sample.get("disparity_offset", 0.0)))
    if offset != 0.0:
        # Both views share K but for the right one's principal point (a stereo folder's doffs): the partner on the
        # right has cx + offset W, on the left (a mirrored pair) cx - offset W.
        K = out["K"].clone()
        K[0, 2] += math.copysign(offset * sample["image"].shape[-1], partner_offset_x)
        out["K"] = K
    return out


def flip_with_swap(sample: Mapping[str, object]) -> dict[str, object]:
    """The training flip: mirror all views and swap target and partner, so the flipped right image is the target.

    The result is again a canonical stereo sample (partner on the right), which keeps one warp direction valid
    for every sample of a batch.
    """
    baseline = float(torch.as_tensor(sample["baseline"]))
    return swap_stereo(mirror_sample(sample), partner_offset_x=-baseline)


class ColourAugmentation(nn.Module):
    """Colour augmentation of Godard et al. 2017, applied on a batch, identical for all views of a sample.

    With probability ``probability`` per sample: ``x -> clip((x ** gamma) * brightness * colour[c], 0, 1)`` with
    ``gamma ~ U(gamma_range)``, ``brightness ~ U(brightness_range)`` and a per-channel ``colour ~ U(colour_range)``.
    The same draw is used for ``image``, ``stereo``, ``context`` and ``context_stereo`` of that sample, so the
    photometric relation between the views is preserved.

    Plain tensor ops rather than kornia.augmentation: kornia's brightness is additive and it has no per-channel
    multiplicative shift, so Godard's scheme would need three kornia ops with hand-shared parameters; these four
    lines run on the GPU batch just the same.
    """

    def __init__(
        self,
        gamma_range: tuple[float, float] = (0.8, 1.2),
        brightness_range: tuple[float, float] = (0.5, 2.0),
        colour_range: tuple[float, float] = (0.8, 1.2),
        probability: float = 0.5,
    ):
        super().__init__()
        for name, (low, high) in (
            ("gamma_range", gamma_range),
            ("brightness_range", brightness_range),
            ("colour_range", colour_range),
        ):
            if not 0 < low <= high:
                raise ValueError(f"{name} must be (low, high) with 0 < low <= high, got {(low, high)}")
        if not 0.0 <= probability <= 1.0:
            raise ValueError(f"probability must be in [0, 1], got {probability}")
        self.gamma_range = tuple(gamma_range)
        self.brightness_range = tuple(brightness_range)
        self.colour_range = tuple(colour_range)
        self.probability = probability

    def sample_parameters(self, batch_size: int, device: torch.device, generator: torch.Generator | None = None):
        """Per-sample ``gamma`` (B,), ``brightness`` (B,), ``colour`` (B, 3) and ``apply`` (B,) bool on ``device``;
        drawn on ``generator``'s device (a CPU generator serves a GPU batch: a few numbers per sample)."""
        draw_on = generator.device if generator is not None else device

        def uniform(shape, bounds):
            low, high = bounds
            return low + (high - low) * torch.rand(shape, device=draw_on, generator=generator)

        gamma = uniform((batch_size,), self.gamma_range)
        brightness = uniform((batch_size,), self.brightness_range)
        colour = uniform((batch_size, 3), self.colour_range)
        apply = torch.rand((batch_size,), device=draw_on, generator=generator) < self.probability
        return tuple(t.to(device) for t in (gamma, brightness, colour, apply))

    def forward(self, batch: Mapping[str, object], generator: torch.Generator | None = None) -> dict[str, object]:
        """Augment ``batch`` (``image`` ``(B, 3, H, W)``, ``context`` ``(B, N, 3, H, W)``, ...); returns a new dict."""
        image = batch["image"]
        check_image(image, "batch['image']", channels=3)
        gamma, brightness, colour, apply = self.sample_parameters(image.shape[0], image.device, generator)
        out = dict(batch)
        for key in IMAGE_KEYS:
            if key not in batch:
                continue
            views = batch[key]
            extra = views.dim() - 4  # 1 for (B, N, 3, H, W)
            shape = (-1,) + (1,) * (views.dim() - 1)
            g = gamma.to(views.dtype).reshape(shape)
            gain = (brightness.reshape(-1, 1) * colour).to(views.dtype).reshape((-1,) + (1,) * extra + (3, 1, 1))
            augmented = (views.clamp(min=0.0) ** g * gain).clamp(0.0, 1.0)
            out[key] = torch.where(apply.reshape(shape), augmented, views)
        return out
