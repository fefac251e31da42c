"""The Python inference API: ``model = superdepth.load(path)``, then ``model.depth(image)``.

::

    import superdepth

    model = superdepth.load("runs/quick/<date_time>/checkpoints/last.ckpt")  # or a .safetensors weights file
    disparity = model.disparity("photo.jpg")   # (H, W) float32, a fraction of the image width
    depth = model.depth("photo.jpg")           # (H, W) float32 metres, from the training calibration
    depth = model.depth(pil_image, K=K)  # another camera: K (3, 3) in pixels at the image's size

``image`` is a path, a PIL image, an (H, W, 3) uint8 array, or a float tensor (B, 3, H, W) or (3, H, W) in
[0, 1]; any size and aspect ratio. Arrays, images and paths give (H, W) float32 NumPy maps; a tensor gives a
tensor (B, 1, H, W) on its own device. Maps are at the input's own size.

How the network sees the image (``resize``):

- ``"stretch"`` (default): resized to the network's training size, as in training, whatever the aspect ratio;
  the disparity is resized back. The network has learnt the training camera's field of view at that aspect.
- ``"native"``: run at the image's own size, padded (edge pixels repeated) up to the next multiple of 32 and
  cropped back: no interpolation of the input, for cameras unlike the training one or for detail. Costlier for
  large images.

Disparity is a fraction of the width, so ``depth = fx * baseline / (disparity * W)`` at any size: ``fx`` from
``K`` (pixels at the input's size) or from the training calibration (``fx / W`` recorded in the weights),
``baseline`` (metres) given or recorded. Runs under ``torch.no_grad`` with the module in eval mode.

Speed (``precision``, ``compile``): ``precision="bf16"`` runs the network under bfloat16 autocast (the disparity
branches still give float32; the maps differ from float32 inference by well under 1 %, tested), about twice as
fast on CPUs with bf16 units and on recent GPUs; ``compile=True`` compiles the depth net with ``torch.compile`` at
the first call of each input size (eager, with a warning, where no compiler is present). The measured latencies:
docs/benchmarks.md.
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from omegaconf import DictConfig
from PIL import Image

from superdepth.checkpoint import resolve_device
from superdepth.checks import check_image
from superdepth.compilation import compile_modules
from superdepth.errors import ConfigError
from superdepth.model_files import load_model

__all__ = [
    "PRECISIONS",
    "RESIZE_MODES",
    "DepthPredictor",
    "calibration_at",
    "disparity_to_metric_depth",
    "load",
    "read_calibration",
]

RESIZE_MODES = ("stretch", "native")
PRECISIONS = ("32", "bf16")
# DispNet's encoder halves the size five times.
_SIZE_MULTIPLE = 32


def load(
    path: str | Path,
    device: str | torch.device | None = None,
    resize: str = "stretch",
    post_process: bool = False,
    precision: str = "32",
    compile: bool = False,
) -> DepthPredictor:
    """A :class:`DepthPredictor` for a checkpoint (``.ckpt``) or a weights file (``.safetensors``), read as data
    only; on ``device`` (``None``: cuda when available, else cpu)."""
    device = resolve_device(None if device is None else str(device))
    module, run_cfg = load_model(path, map_location=device)
    return DepthPredictor(
        module, run_cfg, device=device, resize=resize, post_process=post_process, precision=precision, compile=compile
    )


class DepthPredictor:
    """A trained model for inference: disparity and metric depth of images of any size (module docstring).

    Attributes:
        module: the ``SuperDepthModule`` (eval mode).
        height, width: the network's training size (pixels).
        focal_over_width, baseline: the training calibration (``fx / W`` and metres; 0 when not recorded).
        disparity_offset: the training pair's ``(cx_right - cx_left) / W`` (a stereo folder's ``doffs``; 0 for
            KITTI and for models trained before it was recorded). The network predicts the shift it saw between
            its training views, so depth is ``fx B / ((d + disparity_offset) W)`` whatever the camera.
    """

    def __init__(
        self,
        module: Any,
        run_cfg: DictConfig,
        device: str | torch.device = "cpu",
        resize: str = "stretch",
        post_process: bool = False,
        precision: str = "32",
        compile: bool = False,
    ) -> None:
        if resize not in RESIZE_MODES:
            raise ConfigError(f"resize={resize!r}: choose one of {', '.join(RESIZE_MODES)}")
        precision = str(precision)
        if precision not in PRECISIONS:
            raise ConfigError(f"precision={precision!r}: choose one of {', '.join(PRECISIONS)}")
        if not isinstance(compile, bool):
            raise ConfigError(f"compile={compile!r}: must be true or false")
        self.module = module.eval()
        self.precision = precision
        self.module.eval_post_process = bool(post_process)
        self.device = torch.device(device)
        self.resize = resize
        self.height, self.width = int(run_cfg.resolution.height), int(run_cfg.resolution.width)
        focal_over_width, baseline = (float(v) for v in module.calibration.detach().cpu())
        self.focal_over_width, self.baseline = focal_over_width, baseline
        offset = getattr(module, "disparity_offset", None)
        self.disparity_offset = 0.0 if offset is None else float(offset)
        intrinsics = getattr(module, "intrinsics", None)
        self._intrinsics = None if intrinsics is None or not bool(intrinsics.any()) else intrinsics.cpu().tolist()
        self.compiled = compile and compile_modules([self.module.depth_net], self.device.type, key="compile")

    def __repr__(self) -> str:
        return (
            f"DepthPredictor({self.width}x{self.height}, resize={self.resize!r}, device={self.device}, "
            f"precision={self.precision!r}, "
            f"fx/W={self.focal_over_width:.4f}, baseline={self.baseline:.4f} m)"
        )

    # ------------------------------------------------------------------ public
    def disparity(self, image: Any) -> np.ndarray | torch.Tensor:
        """Disparity as a fraction of the image width, at the input's size: (H, W) float32 array, or
        (B, 1, H, W) for a tensor input."""
        batch, as_tensor = _as_batch(image)
        disparity = self.disparity_batch(batch)
        return disparity.to(batch.device) if as_tensor else disparity[0, 0].numpy()

    def depth(
        self, image: Any, K: Any = None, baseline: float | None = None, calib: str | Path | None = None
    ) -> np.ndarray | torch.Tensor:
        """Depth in metres at the input's size (shapes as :meth:`disparity`).

        ``K``: (3, 3) intrinsics in pixels at the input's size (only ``fx = K[0, 0]`` enters depth); default the
        training calibration's ``fx / W`` times the input width. ``baseline``: metres; default the training one.
        ``calib``: a stereo folder's ``calib.yaml`` instead of both (its K scaled to the input where it states its
        image size).
        """
        batch, as_tensor = _as_batch(image)
        if calib is not None:
            if K is not None or baseline is not None:
                raise ConfigError("give calib= or K= / baseline=, not both")
            K, baseline = calibration_at(calib, batch.shape[-1], batch.shape[-2])
        disparity = self.disparity_batch(batch)
        depth = disparity_to_metric_depth(
            disparity, self.focal_px(batch.shape[-1], K), self.baseline_m(baseline), self.disparity_offset
        )
        return depth.to(batch.device) if as_tensor else depth[0, 0].numpy()

    def focal_px(self, width: int, K: Any = None) -> float:
        """The focal length (pixels) at an image ``width``: ``K[0, 0]`` if given, else the training calibration's."""
        if K is not None:
            matrix = np.asarray(K.cpu() if torch.is_tensor(K) else K, dtype=np.float64)
            if matrix.shape != (3, 3) or not np.isfinite(matrix).all() or matrix[0, 0] <= 0:
                raise ConfigError(f"K must be a finite (3, 3) matrix with fx > 0, got {matrix.tolist()}")
            return float(matrix[0, 0])
        if self.focal_over_width <= 0:
            raise ConfigError("this model has no training calibration: give K= (and baseline=) for metric depth")
        return self.focal_over_width * width

    def baseline_m(self, baseline: float | None = None) -> float:
        """``baseline`` (metres, > 0) if given, else the training calibration's."""
        if baseline is not None:
            real = isinstance(baseline, numbers.Real) and not isinstance(baseline, bool)
            if not (real and math.isfinite(baseline) and baseline > 0):
                raise ConfigError(f"baseline={baseline}: must be a number of metres > 0")
            return float(baseline)
        if self.baseline <= 0:
            raise ConfigError("this model has no training calibration: give baseline= (metres) for metric depth")
        return self.baseline

    def intrinsics(self, width: int, height: int) -> np.ndarray | None:
        """The training camera's (3, 3) intrinsics scaled to ``width`` x ``height`` pixels; ``None`` for a model
        trained before they were recorded."""
        if self._intrinsics is None:
            return None
        fx, fy, cx, cy = self._intrinsics  # fractions of the training size, self.width x self.height
        # Pixel centres at integers (align_corners=False), as the loaders scale K: cx' = (cx + 0.5) s - 0.5.
        sx, sy = width / self.width, height / self.height
        cx_px, cy_px = (cx * self.width + 0.5) * sx - 0.5, (cy * self.height + 0.5) * sy - 0.5
        return np.array([[fx * width, 0.0, cx_px], [0.0, fy * height, cy_px], [0.0, 0.0, 1.0]])

    def disparity_batch(self, images: torch.Tensor) -> torch.Tensor:
        """Disparity (B, 1, H, W) float32 on the CPU, a fraction of width, of images (B, 3, H, W) in [0, 1]."""
        check_image(images, "images", channels=3, floating=True)
        return torch.cat(self._disparities([images[i : i + 1] for i in range(images.shape[0])]))

    def disparity_of_frames(self, frames: list[np.ndarray]) -> list[np.ndarray]:
        """Disparity (H_i, W_i) float32 of each (H_i, W_i, 3) uint8 frame, sizes free: one network batch for
        ``resize="stretch"`` (what ``superdepth-predict`` runs), one network call per frame for ``"native"``."""
        images = [_as_batch(frame)[0] for frame in frames]
        return [disparity[0, 0].numpy() for disparity in self._disparities(images)]

    def _disparities(self, images: list[torch.Tensor]) -> list[torch.Tensor]:
        """Disparity (1, 1, H_i, W_i) of each image (1, 3, H_i, W_i), float32 on the CPU."""
        autocast = torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16")
        with torch.no_grad(), autocast:
            if self.resize == "stretch":
                network_input = torch.cat(
                    [_resize(image.float().cpu(), self.height, self.width, antialias=True) for image in images]
                )
                disparity = self.module.predict_disparity(network_input.to(self.device)).float().cpu()
                outputs = [_resize(d[None], *image.shape[-2:]) for d, image in zip(disparity, images)]
            else:
                outputs = [self._native_disparity(image.float().cpu()) for image in images]
        return outputs

    def _native_disparity(self, image: torch.Tensor) -> torch.Tensor:
        height, width = image.shape[-2:]
        padded_h = math.ceil(height / _SIZE_MULTIPLE) * _SIZE_MULTIPLE
        padded_w = math.ceil(width / _SIZE_MULTIPLE) * _SIZE_MULTIPLE
        padded = F.pad(image, (0, padded_w - width, 0, padded_h - height), mode="replicate")
        disparity = self.module.predict_disparity(padded.to(self.device)).float().cpu()
        # A fraction of the padded width: the same disparity in pixels is a larger fraction of the image.
        return disparity[..., :height, :width] * (padded_w / width)


def read_calibration(path: str | Path) -> Any:
    """The :class:`~superdepth.data.stereo_folder.layout.StereoCalibration` of a ``calib.yaml``, checked."""
    # superdepth.data pulls in kornia (~0.3 s): only a command given a calibration file pays it.
    from superdepth.data.stereo_folder.layout import read_stereo_calibration

    return read_stereo_calibration(Path(path).expanduser())


def calibration_at(path: str | Path, width: int, height: int) -> tuple[np.ndarray, float]:
    """``(K (3, 3) pixels at width x height, baseline m)`` of a ``calib.yaml`` (:mod:`superdepth.data.stereo_folder`):
    its K scaled from the size it states, or taken as is where it states none."""
    calibration = read_calibration(path)
    return calibration.K_at(width, height), calibration.baseline


def disparity_to_metric_depth(
    disparity: torch.Tensor, focal_px: float, baseline_m: float, disparity_offset: float = 0.0
) -> torch.Tensor:
    """Depth (metres) of disparity (..., H, W) as a fraction of width: ``fx B / ((d + o) W)``, ``o`` the training
    pair's ``(cx_right - cx_left) / W`` (0 for KITTI); tiny disparities clamp."""
    width = disparity.shape[-1]
    return (focal_px * baseline_m / width) / (disparity + disparity_offset).clamp_min(1e-6)


def _resize(tensor: torch.Tensor, height: int, width: int, antialias: bool = False) -> torch.Tensor:
    """Bilinear resize of (B, C, H, W). ``antialias``: an image for the network, shrunk as training's loader
    shrinks it (PIL's bilinear filter widens to the scale factor); a disparity map goes back to the image's size
    plainly, as the evaluation protocol resizes it."""
    if tuple(tensor.shape[-2:]) == (height, width):
        return tensor
    return F.interpolate(tensor, size=(height, width), mode="bilinear", align_corners=False, antialias=antialias)


def _as_batch(image: Any) -> tuple[torch.Tensor, bool]:
    """``(images (B, 3, H, W) float32 in [0, 1], the input was a tensor)``; a clear error for anything else."""
    if torch.is_tensor(image):
        tensor = image[None] if image.ndim == 3 else image
        if tensor.ndim != 4 or tensor.shape[1] != 3 or not tensor.is_floating_point():
            raise ConfigError(
                f"image tensor: expected float (B, 3, H, W) or (3, H, W) in [0, 1], got {tuple(image.shape)} "
                f"{image.dtype}"
            )
        if not bool(torch.isfinite(tensor).all()) or float(tensor.min()) < 0 or float(tensor.max()) > 1:
            raise ConfigError("image tensor: values must be finite and in [0, 1] (divide 8-bit images by 255)")
        return tensor, True
    if isinstance(image, (str, Path)):
        # superdepth.data.kitti pulls in kornia (~0.3 s): kept off the start-up of superdepth-predict, which
        # imports this module and reads its images itself.
        from superdepth.data.kitti.frames import read_rgb_image

        image = read_rgb_image(Path(image).expanduser())
    if isinstance(image, Image.Image):
        image = np.asarray(image.convert("RGB"))
    if isinstance(image, np.ndarray):
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ConfigError(f"image array: expected (H, W, 3) uint8 RGB, got {image.shape} {image.dtype}")
        # np.array copies: a PIL image gives a read-only view, which torch warns about.
        return torch.from_numpy(np.array(image)).permute(2, 0, 1)[None].float().div(255.0), False
    raise ConfigError(
        f"image: expected a path, a PIL image, an (H, W, 3) uint8 array or a (B, 3, H, W) tensor, got "
        f"{type(image).__name__}"
    )
