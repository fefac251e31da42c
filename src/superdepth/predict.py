"""Run a trained model on your own images and videos: ``python -m superdepth.predict checkpoint=PATH input=...``.

Console script ``superdepth-predict``; configuration ``conf/predict.yaml``. ``input`` is an image or video file,
a folder (its images and videos, sorted), or a glob pattern (``'photos/*.jpg'``). Each input's outputs keep its
path relative to the folder the input names (a folder itself, a file's folder, a glob's base) with the suffix
dropped, ``<name>``: ``input='shots/*/frame.png'`` writes ``a/frame_disp.png`` and ``b/frame_disp.png``. Two
inputs that would share a ``<name>`` (``frame.png`` and ``frame.jpg`` side by side) are refused up front. For
each image ``<name>`` it writes into ``output_dir``:

- ``<name>_disp.png``: the disparity, colour-mapped (magma; per-image range, or ``disp_range=[lo,hi]`` as a
  fraction of width for comparable colours), at the input image's size;
- ``<name>_depth.npy``: depth in metres, float32 (H, W), when a focal length and baseline are known: the
  checkpoint's training calibration (recorded during training), or ``focal_px=`` (at the input width) and
  ``baseline_m=``; since disparity is a fraction of width, depth = (f / W) B / d at any size;
- ``<name>.ply`` with ``point_cloud=true``: the coloured point cloud through the intrinsics: ``focal_px`` and
  ``principal_point`` where given, else the training camera's scaled to the input (the image centre for a model
  trained before they were recorded).

A video (``.mp4 .avi .mov .mkv .webm``, or any other file FFmpeg opens when named explicitly) is decoded
lazily with PyAV, one frame at a time, and its frames are predicted like images: frame ``i`` of ``<video>``
gives ``<video>/<video>_<i:06d>_disp.png`` (and ``_depth.npy``, ``.ply``) in a subfolder of ``output_dir``,
since one clip makes thousands of files; ``i`` counts the video's frames from 0. ``every_n_frames`` keeps every
n-th frame, ``max_frames`` caps how many are predicted per video, and ``video_out=true`` also encodes the
colour-mapped disparity as ``<video>_disp.mp4`` (h264, else mpeg4) at the source frame rate divided by
``every_n_frames``, so it plays in real time.

Images are resized to the checkpoint's training resolution (``resize=stretch``, as in training; an input of
another aspect ratio is reported once per size), or run at their own size padded to multiples of 32
(``resize=native``), through :class:`superdepth.inference.DepthPredictor`, and processed in batches
(``batch_size``; frames of several inputs share a batch), on the GPU when available (``device=``). An unreadable
input is reported with its path and skipped; the others are still written, and the exit status is non-zero if
any input failed. A video
that stops decoding part-way (a corrupt packet, or fewer frames than its container announces: a truncated file)
keeps the frames already written and is reported with the frame it stopped at. Checkpoints are read as data only.

The configuration, the checkpoint and the inputs are checked before anything is created: a missing or unsafe
checkpoint, an input that names nothing, an ``output_dir`` that is a file, a bad value print one line
``superdepth-predict: error: <key>=...`` and exit with status 2 (:mod:`superdepth.errors`). The log goes to the
console and, once ``output_dir`` exists, to ``<output_dir>/predict.log``.
"""

from __future__ import annotations

import glob
import logging
import math
import os
import re
import runpy
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from PIL import Image
from rich.progress import Progress

from superdepth import viz
from superdepth.checkpoint import resolve_device
from superdepth.errors import ConfigError, DataError
from superdepth.inference import PRECISIONS, RESIZE_MODES, DepthPredictor, disparity_to_metric_depth, read_calibration
from superdepth.io.ply import write_ply
from superdepth.io.video import (
    VIDEO_SUFFIXES,
    DisparityVideoWriter,
    VideoDecodeError,
    VideoReader,
    require_video_support,
)
from superdepth.model_files import load_model
from superdepth.output_folder import check_output_dir, create_output_dir, log_file

__all__ = [
    "collect_inputs",
    "output_prefixes",
    "predict",
]

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm"}

LOG_FILE = "predict.log"

_GLOB_MAGIC = re.compile(r"[*?[]")
# What is written per picture (appended to its stem) and per video (to its prefix): the writers below and the
# check that no output lands on an input both read these.
DISP_SUFFIX, DEPTH_SUFFIX, CLOUD_SUFFIX = "_disp.png", "_depth.npy", ".ply"
VIDEO_SUFFIX = "_disp.mp4"
# Above this, baseline_m is more likely millimetres than metres (stereo rigs on cars and robots: 0.05-1.5 m).
_WIDEST_PLAUSIBLE_BASELINE_M = 5.0


def collect_inputs(spec: str) -> list[Path]:
    """The image and video files that ``spec`` (a file, a folder, or a glob pattern) names, sorted.

    Raises :class:`ConfigError` naming ``input=`` when it names nothing to predict.
    """
    path = Path(spec).expanduser()
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES | VIDEO_SUFFIXES and p.is_file())
        if not files:
            suffixes = " ".join(sorted(IMAGE_SUFFIXES | VIDEO_SUFFIXES))
            raise ConfigError(f"input={spec}: the folder holds no image or video file ({suffixes})")
        return files
    if path.is_file():
        return [path]
    if not _GLOB_MAGIC.search(str(path)):
        raise ConfigError(f"input={spec}: no such file or folder")
    files, seen = [], set()
    for match in sorted(glob.glob(str(path))):
        key = os.path.abspath(match)  # 'a/*/../x.png' matches one file under several names
        if Path(match).is_file() and key not in seen:
            seen.add(key)
            files.append(Path(match))
    if not files:
        raise ConfigError(f"input={spec}: the pattern matches no file")
    return files


def _input_root(spec: str, files: list[Path]) -> Path:
    """The folder the outputs' relative paths start from: a folder input itself, a file's folder, or a glob's
    base (its leading components without wildcards; the files' common folder if a '..' leads out of it)."""
    path = Path(spec).expanduser()
    if path.is_dir():
        return path
    if path.is_file():
        return path.parent
    static = []
    for part in path.parts[:-1]:
        if _GLOB_MAGIC.search(part):
            break
        static.append(part)
    base = os.path.abspath(Path(*static)) if static else os.path.abspath(".")
    absolute = [os.path.abspath(f) for f in files]
    if all(os.path.commonpath([base, f]) == base for f in absolute):
        return Path(base)
    return Path(os.path.commonpath([os.path.dirname(f) for f in absolute]))


def output_prefixes(spec: str, files: list[Path], output_dir: Path) -> dict[Path, Path]:
    """Where each input's outputs go: ``output_dir / <its folder relative to the input root> / <its stem>``.

    The outputs are ``<prefix>_disp.png``, ``_depth.npy``, ``.ply`` (a video: ``<prefix>/<stem>_<i:06d>_...``
    and ``<prefix>_disp.mp4``), so two inputs with one prefix would overwrite each other's (``frame.png`` and
    ``frame.jpg`` side by side): that is refused with a :class:`ConfigError` naming both, before anything is done.
    """
    root = os.path.abspath(_input_root(spec, files))
    prefixes: dict[Path, Path] = {}
    first_with: dict[str, Path] = {}
    for file in files:
        relative = Path(os.path.relpath(os.path.abspath(file), root))
        prefix = relative.parent / relative.stem
        key = os.path.normcase(str(prefix))
        if key in first_with:
            raise ConfigError(
                f"input={spec}: {first_with[key]} and {file} would both be written as {output_dir / prefix}_* "
                "(outputs are named after the input without its suffix); rename one, or predict them separately"
            )
        first_with[key] = file
        prefixes[file] = output_dir / prefix
    _refuse_outputs_over_inputs(spec, prefixes)
    return prefixes


def _refuse_outputs_over_inputs(spec: str, prefixes: dict[Path, Path]) -> None:
    """:class:`ConfigError` where an input is also an output of the run (``output_dir`` = the input folder with
    ``x.png`` and ``x_disp.png`` beside it, or a rerun there): it would be overwritten before it is read, and
    every later run would predict the previous run's colour maps again."""
    inputs = {os.path.normcase(os.path.abspath(file)): file for file in prefixes}
    for file, prefix in prefixes.items():
        if file.suffix.lower() in VIDEO_SUFFIXES:
            outputs = [Path(f"{prefix}{VIDEO_SUFFIX}")]
            frames = os.path.normcase(os.path.abspath(prefix))
            inside = [f for key, f in inputs.items() if os.path.dirname(key) == frames]
            if inside:
                raise ConfigError(
                    f"input={spec}: {inside[0]} is an input inside {prefix}, the folder the frames of {file} are "
                    "written to; give an output_dir outside the input folders"
                )
        else:
            outputs = [Path(f"{prefix}{suffix}") for suffix in (DISP_SUFFIX, DEPTH_SUFFIX, CLOUD_SUFFIX)]
        for output in outputs:
            clash = inputs.get(os.path.normcase(os.path.abspath(output)))
            if clash is not None:
                raise ConfigError(
                    f"input={spec}: {clash} is an input and also where the outputs of {file} go, so it would be "
                    "overwritten (and a rerun would predict the outputs again); give an output_dir outside the input "
                    "folders"
                )


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_frame_selection(every_n_frames: Any, max_frames: Any) -> None:
    """:class:`ConfigError` (a ``ValueError``) naming the key unless both are valid."""
    if not _is_count(every_n_frames):
        raise ConfigError(f"every_n_frames={every_n_frames}: must be an integer >= 1")
    if max_frames is not None and not _is_count(max_frames):
        raise ConfigError(f"max_frames={max_frames}: must be null or an integer >= 1")


def _check_config(cfg: DictConfig) -> dict[Path, Path]:
    """Refuse an invalid configuration with a :class:`ConfigError` naming the key, before any model is loaded
    or any file written; returns each input file's output prefix (:func:`output_prefixes`)."""
    for key, example in (
        ("checkpoint", "checkpoint=runs/quick/<date_time>/checkpoints/last.ckpt"),
        ("input", "input=photos/, input=frame.png or input='drive/*.jpg'"),
    ):
        if OmegaConf.is_missing(cfg, key) or cfg.get(key) in (None, ""):
            raise ConfigError(f"{key}= is required, e.g. {example}")
    checkpoint = Path(str(cfg.checkpoint)).expanduser()
    if not checkpoint.exists():
        raise ConfigError(f"checkpoint={cfg.checkpoint}: no such file")
    if not checkpoint.is_file():
        raise ConfigError(f"checkpoint={cfg.checkpoint}: not a file (a run's checkpoints/last.ckpt, for example)")
    _check_frame_selection(cfg.every_n_frames, cfg.max_frames)
    if cfg.resize not in RESIZE_MODES:
        raise ConfigError(f"resize={cfg.resize}: choose one of {', '.join(RESIZE_MODES)}")
    if str(cfg.precision) not in PRECISIONS:
        raise ConfigError(f"precision={cfg.precision}: choose one of {', '.join(PRECISIONS)}")
    if cfg.get("calib") is not None:
        given = [key for key in ("focal_px", "baseline_m", "principal_point") if cfg.get(key) is not None]
        if given:
            raise ConfigError(f"calib={cfg.calib}: it holds the camera; leave out {', '.join(given)}")
        try:
            read_calibration(cfg.calib)  # read and checked before anything is loaded or written
        except DataError as error:
            raise ConfigError(f"calib={cfg.calib}: {error}") from None
    point = cfg.get("principal_point")
    if point is not None and not (OmegaConf.is_list(point) and len(point) == 2 and all(_is_number(v) for v in point)):
        shown = OmegaConf.to_container(point) if OmegaConf.is_list(point) else point
        raise ConfigError(f"principal_point={shown}: must be null or [cx, cy] in pixels at the input's size")
    if not _is_count(cfg.batch_size):
        raise ConfigError(f"batch_size={cfg.batch_size}: must be an integer >= 1")
    for key in ("focal_px", "baseline_m"):
        value = cfg.get(key)
        if value is not None and not (_is_number(value) and value > 0):
            raise ConfigError(f"{key}={value}: must be null or a number > 0")
    disp_range = cfg.get("disp_range")
    if disp_range is not None and not (
        OmegaConf.is_list(disp_range)
        and len(disp_range) == 2
        and all(_is_number(v) for v in disp_range)
        and disp_range[0] < disp_range[1]
    ):
        shown = OmegaConf.to_container(disp_range) if OmegaConf.is_list(disp_range) else disp_range
        raise ConfigError(f"disp_range={shown}: must be null or [lo, hi] with lo < hi (fractions of the width)")
    # matplotlib adds ~0.2 s to the start-up of superdepth-predict (--help included)
    from matplotlib import colormaps

    if cfg.colormap not in colormaps:
        raise ConfigError(f"colormap={cfg.colormap}: unknown; matplotlib knows e.g. magma, viridis, plasma, inferno")
    if cfg.device is not None:
        try:
            device = torch.device(str(cfg.device))
        except (RuntimeError, ValueError):
            raise ConfigError(f"device={cfg.device}: not a device (cpu, cuda, cuda:1; null: cuda if any)") from None
        cuda_count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if device.type == "cuda" and (device.index or 0) >= cuda_count:
            raise ConfigError(f"device={cfg.device}: no such CUDA device here ({cuda_count} available)")
    output_dir = check_output_dir(cfg.output_dir)
    spec = str(cfg.input)
    files = collect_inputs(spec)
    if any(file.suffix.lower() in VIDEO_SUFFIXES for file in files):
        require_video_support()  # before anything is loaded or written
    return output_prefixes(spec, files, output_dir)


@dataclass(frozen=True)
class _Frame:
    """One picture to predict: ``rgb`` (H, W, 3) uint8, written as ``<stem>_disp.png`` (and depth, PLY).

    ``source`` is the image or video file and ``prefix`` its output prefix (:func:`output_prefixes`; ``stem``
    for an image); ``video_rate`` the frame rate of the written frame sequence (frames per second), ``None`` for
    an image or a video whose rate is unknown.
    """

    source: Path
    prefix: Path
    stem: Path
    rgb: np.ndarray
    is_video_frame: bool
    video_rate: Fraction | None = None


def _open_input(path: Path, every_n_frames: int, max_frames: int | None) -> np.ndarray | VideoReader:
    """An image's pixels (H, W, 3) uint8, or an open :class:`VideoReader`; ``OSError`` saying why otherwise.

    A file with neither an image nor a video suffix (named explicitly, or matched by a glob) is tried as an
    image first, then as a video.
    """
    # superdepth.data.kitti pulls in kornia (~0.3 s): kept off the start-up of superdepth-predict
    from superdepth.data.kitti.frames import read_rgb_image

    suffix = path.suffix.lower()
    if suffix in VIDEO_SUFFIXES:
        try:
            return VideoReader(path, every_n_frames, max_frames)
        except VideoDecodeError as error:
            raise OSError(f"unreadable video ({error})") from error
    try:
        return np.array(read_rgb_image(path), dtype=np.uint8)  # a writable copy: torch.from_numpy warns otherwise
    except (OSError, DataError) as image_error:  # read_rgb_image names the file for anything it cannot decode
        if suffix in IMAGE_SUFFIXES:
            raise OSError(f"unreadable image ({image_error})") from image_error
        try:
            return VideoReader(path, every_n_frames, max_frames)
        except VideoDecodeError as video_error:
            raise OSError(f"unreadable: neither an image ({image_error}) nor a video ({video_error})") from None


def _video_frames(reader: VideoReader, prefix: Path, failed: dict[str, str], progress: Any) -> Iterator[_Frame]:
    """The frames of an open video, written into the folder ``prefix`` as ``<stem>_<i:06d>``; closes the reader."""
    path = reader.path
    prefix.mkdir(parents=True, exist_ok=True)
    rate = reader.frame_rate / reader.every_n_frames if reader.frame_rate else None
    task = progress.add_task(f"{path.name} frames", total=reader.frame_count)
    kept = 0
    try:
        with reader:
            for index, rgb in reader:
                yield _Frame(path, prefix, prefix / f"{prefix.name}_{index:06d}", rgb, True, rate)
                kept += 1
                progress.advance(task)
    except VideoDecodeError as error:
        reason = f"video stopped at frame {error.frame_index}, {kept} frames before it written ({error})"
        failed[str(path)] = reason
        log.error("%s: %s", path, reason)
    finally:
        progress.remove_task(task)


def _frames(
    prefixes: dict[Path, Path], every_n_frames: int, max_frames: int | None, failed: dict[str, str], progress: Any
) -> Iterator[_Frame]:
    """Every picture to predict, images and video frames in input order; failures go into ``failed``."""
    inputs_task = progress.add_task("inputs", total=len(prefixes))
    for path, prefix in prefixes.items():
        try:
            opened = _open_input(path, every_n_frames, max_frames)
        except OSError as error:
            failed[str(path)] = str(error)
            log.error("%s: skipped, %s", path, error)
        else:
            if isinstance(opened, VideoReader):
                yield from _video_frames(opened, prefix, failed, progress)
            else:
                yield _Frame(path, prefix, prefix, opened, False)
        progress.advance(inputs_task)


def _batched(frames: Iterable[_Frame], batch_size: int) -> Iterator[list[_Frame]]:
    batch: list[_Frame] = []
    for frame in frames:
        batch.append(frame)
        if len(batch) == batch_size:
            yield batch
            batch = []
    if batch:
        yield batch


class _VideoOutputs:
    """The ``<video>_disp.mp4`` being written; a video's frames arrive consecutively, so one is open at a time."""

    def __init__(self) -> None:
        self._source: Path | None = None
        self._writer: DisparityVideoWriter | None = None
        self.written: list[str] = []

    def write(self, frame: _Frame, colours: np.ndarray) -> None:
        if frame.source != self._source:
            self.close()
            self._source = frame.source
            path = frame.prefix.with_name(f"{frame.prefix.name}{VIDEO_SUFFIX}")
            # 25 fps when the container records no rate: the commonest default, and any rate plays.
            rate = frame.video_rate or Fraction(25)
            self._writer = DisparityVideoWriter(path, rate, colours.shape[1], colours.shape[0])
            self.written.append(str(path))
        self._writer.write(colours)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
        self._source, self._writer = None, None


def _intrinsics(
    cfg: DictConfig, predictor: DepthPredictor, width: int, height: int, calibration: Any = None
) -> np.ndarray | None:
    """The (3, 3) intrinsics of a ``width`` x ``height`` input: ``calibration``'s (``calib=``, read once), or
    ``focal_px`` / ``principal_point`` where given, else the training camera's scaled to the input (its principal
    point too), else the image centre; ``None`` when no focal length is known."""
    if calibration is not None:
        return calibration.K_at(width, height)
    recorded = predictor.intrinsics(width, height)
    if cfg.focal_px is not None:
        fx = fy = float(cfg.focal_px)
    elif recorded is not None:
        fx, fy = recorded[0, 0], recorded[1, 1]
    elif predictor.focal_over_width > 0:
        fx = fy = predictor.focal_over_width * width
    else:
        return None
    if cfg.principal_point is not None:
        cx, cy = (float(v) for v in cfg.principal_point)
    elif recorded is not None and cfg.focal_px is None:
        cx, cy = recorded[0, 2], recorded[1, 2]
    else:
        cx, cy = (width - 1) / 2, (height - 1) / 2
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _warn_one_focal_for_several_widths(cfg: DictConfig, width: int, widths: list[int]) -> None:
    """Warn once when ``focal_px`` (pixels at the input width) meets a second input width: it can be right for
    one of them at most, and depth scales with it."""
    if cfg.focal_px is None or width in widths:
        return
    widths.append(width)
    if len(widths) == 2:
        log.warning(
            "focal_px=%g is a focal length at one image width, but the inputs are %d and %d px wide: depth of the "
            "images of the other width is off by the ratio of the widths; predict each size with its own focal_px",
            cfg.focal_px,
            *widths,
        )


def _warn_offset_unlike_training(calibration: Any, predictor: DepthPredictor, width: int) -> bool:
    """Warn when ``calib=``'s ``doffs`` is not the training pair's: the network predicts the shift between the
    views it was trained on, so depth adds the training offset and the file's goes unused. True once checked."""
    offset = calibration.disparity_offset(width)
    if abs(offset - predictor.disparity_offset) > 1e-4:
        log.warning(
            "calib=%s: doffs=%g px (%.5f of the width), but the model was trained on a pair with %.5f: depth uses "
            "the training pair's offset, which the predicted disparity carries",
            calibration.path,
            calibration.doffs,
            offset,
            predictor.disparity_offset,
        )
    return True


def _report_resize(predictor: DepthPredictor, width: int, height: int, reported: set[tuple[int, int]]) -> None:
    """Say once per input size how the network saw it: stretched to another aspect ratio, or padded."""
    if (width, height) in reported:
        return
    reported.add((width, height))
    if predictor.resize == "native":
        log.info("%dx%d input: run at its own size, padded to multiples of 32", width, height)
        return
    aspect, network_aspect = width / height, predictor.width / predictor.height
    if abs(aspect / network_aspect - 1) > 0.02:
        log.warning(
            "%dx%d input (aspect %.2f) is stretched to the network's %dx%d (aspect %.2f), as in training; the maps "
            "are resized back to %dx%d. resize=native runs it at its own aspect (padded to multiples of 32)",
            width,
            height,
            aspect,
            predictor.width,
            predictor.height,
            network_aspect,
            width,
            height,
        )


def predict(cfg: DictConfig) -> dict[str, Any]:
    """Predict every input; returns ``{"written": [...], "failed": {path: reason}}``.

    The configuration, the inputs and their output names are checked first, then the checkpoint is loaded, and
    only then is ``output_dir`` created (with the log ``predict.log``): an invalid configuration raises a
    :class:`~superdepth.errors.SuperDepthError` and creates nothing. ``written`` lists every file written, each
    once: no two inputs share an output name (:func:`output_prefixes`).
    """
    prefixes = _check_config(cfg)
    every_n_frames, max_frames = cfg.every_n_frames, cfg.max_frames
    device = resolve_device(cfg.device)
    module, run_cfg = load_model(cfg.checkpoint, map_location=device)
    predictor = DepthPredictor(
        module,
        run_cfg,
        device=device,
        resize=cfg.resize,
        post_process=bool(cfg.post_process),
        precision=str(cfg.precision),
        compile=bool(cfg.compile),
    )
    calibration = read_calibration(cfg.calib) if cfg.get("calib") is not None else None
    if cfg.baseline_m is not None and cfg.baseline_m > _WIDEST_PLAUSIBLE_BASELINE_M:
        log.warning(
            "baseline_m=%g: metres (a baseline written in millimetres, 120 for 12 cm, makes every depth 1000x too "
            "large); and a monocular model keeps its training rig's baseline (leave baseline_m unset)",
            cfg.baseline_m,
        )
    baseline = float(cfg.baseline_m) if cfg.baseline_m is not None else predictor.baseline
    if calibration is not None:
        baseline = calibration.baseline
    warned_offset = False
    reported_sizes: set[tuple[int, int]] = set()
    widths: list[int] = []  # the input widths seen, in order
    vmin, vmax = (None, None) if cfg.disp_range is None else (float(cfg.disp_range[0]), float(cfg.disp_range[1]))
    output_dir = create_output_dir(cfg.output_dir)
    written: list[str] = []
    failed: dict[str, str] = {}
    predicted = 0
    videos = _VideoOutputs()
    with log_file(output_dir / LOG_FILE), Progress(disable=not cfg.progress_bar) as progress:
        try:
            frames = _frames(prefixes, every_n_frames, max_frames, failed, progress)
            for batch in _batched(frames, int(cfg.batch_size)):
                disparities = predictor.disparity_of_frames([frame.rgb for frame in batch])
                for frame, disp_full in zip(batch, disparities):
                    h, w = frame.rgb.shape[:2]
                    _report_resize(predictor, w, h, reported_sizes)
                    _warn_one_focal_for_several_widths(cfg, w, widths)
                    colours = viz.colorize(disp_full, cmap=cfg.colormap, vmin=vmin, vmax=vmax)
                    frame.stem.parent.mkdir(parents=True, exist_ok=True)  # a glob's subfolders: a/frame, b/frame
                    Image.fromarray(colours).save(f"{frame.stem}{DISP_SUFFIX}")
                    written.append(f"{frame.stem}{DISP_SUFFIX}")
                    if frame.is_video_frame and cfg.video_out:
                        videos.write(frame, colours)
                    K = _intrinsics(cfg, predictor, w, h, calibration)
                    if calibration is not None and not warned_offset:
                        warned_offset = _warn_offset_unlike_training(calibration, predictor, w)
                    if K is not None and baseline > 0:
                        depth = disparity_to_metric_depth(
                            torch.from_numpy(disp_full), K[0, 0], baseline, predictor.disparity_offset
                        ).numpy()
                        np.save(f"{frame.stem}{DEPTH_SUFFIX}", depth)
                        written.append(f"{frame.stem}{DEPTH_SUFFIX}")
                        if cfg.point_cloud:
                            write_ply(Path(f"{frame.stem}{CLOUD_SUFFIX}"), depth, frame.rgb, K)
                            written.append(f"{frame.stem}{CLOUD_SUFFIX}")
                predicted += len(batch)
        finally:
            videos.close()
        written.extend(videos.written)
        if predicted and not any(p.endswith(DEPTH_SUFFIX) for p in written):
            log.warning("no depth written: the checkpoint has no training calibration; give focal_px= and baseline_m=")
    return {"written": written, "failed": failed}


if __name__ == "__main__":
    # `python -m superdepth.predict` stays the documented alias of the console script, whose command line lives in
    # superdepth.cli.predict (run by name: that module imports this one).
    runpy.run_module("superdepth.cli.predict", run_name="__main__", alter_sys=True)
