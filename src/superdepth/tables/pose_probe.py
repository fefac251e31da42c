"""Pose probe: pose-only training on fixed depth, a fast check of what the pose stage can learn.

``PoseNet(num_context=2)`` alone is trained with the pose stage's ``MultiViewLoss(alpha=0.05)`` on the triplets
``(t - 1, t, t + 1)`` of long drives of the synthetic world (KITTI raw layout), with the target's depth held
fixed: the world's ground truth (``--depth gt``) or a trained stereo checkpoint's (``--depth PATH.ckpt``). No
Lightning and no loader in the loop: every triplet is read once into memory, then a plain Adam loop with a cosine
learning-rate decay runs over random batches, with optional mirror, context-order and colour augmentations.
With the ground-truth depth it separates the pose net's learning from the depth net's errors; with a stereo
checkpoint it shows what that depth costs.

Every ``--eval-every`` steps and at the end, the motion predicted from ``t`` to ``t + 1`` is scored on the train
drives and on the test drive against the true ``context_pose``: mean translation error (metres, beside the mean
true translation), mean rotation error (degrees), and the KITTI devkit t_rel (%) / r_rel (deg per 100 m) of the
chained trajectory of each drive (segments of 100 .. 800 m that are shorter than the drive; ``null`` where
none is). The constant-velocity baseline (the mean true motion of the train triplets,
:func:`superdepth.evaluation.constant_velocity.mean_motion`) is scored the same way once. Writes one JSON file
(arguments, the evaluations, the final metrics, times), atomically at the end.

Drives are numbered as the world's odometry sequences: number ``n`` is the raw drive folder
``<date>_drive_{n+1:04d}_sync`` (:func:`superdepth.data.synthetic.world.drive_name`), looked up in the world's
``raw/`` tree.

    python experiments/pose_probe.py --world WORLD --train 10,11,12 --test 13 --output results/pose_probe.json
        [--depth gt|PATH.ckpt] [--resolution 256x96] [--steps 3000] [--batch 8] [--lr 5e-4]
        [--final-lr-factor 0.05] [--flip 0.5] [--reverse 0.5] [--colour 0.5] [--eval-every 1000] [--seed 0]
        [--threads N] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import shlex
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader

from superdepth.checkpoint import CheckpointError, load_module
from superdepth.data.datamodule import collate_samples
from superdepth.data.kitti.raw import KittiRawDataset
from superdepth.data.transforms import ColourAugmentation, mirror_sample
from superdepth.evaluation.constant_velocity import mean_motion
from superdepth.geometry.camera import disparity_to_depth
from superdepth.geometry.pose import chain_relative_poses, invert_pose, matrix_to_log_quaternion
from superdepth.losses.objectives import MultiViewLoss
from superdepth.metrics.odometry import KITTI_SEGMENT_LENGTHS, kitti_odometry_errors
from superdepth.networks.posenet import PoseNet
from superdepth.system import NonFiniteLossError
from superdepth.tables.driver import configure_logging

__all__ = [
    "SKY_DEPTH_M",
    "Triplets",
    "build_parser",
    "constant_velocity_scores",
    "find_drive",
    "learning_rate",
    "load_stereo_module",
    "load_triplets",
    "main",
    "motion_scores",
    "parse_drives",
    "parse_resolution",
    "reduce_depth",
    "run",
    "stereo_depth",
    "training_batch",
]

log = logging.getLogger(__name__)

# Depth given to pixels without ground truth (sky, beyond the depth PNG's 250 m): far enough that the warp moves
# them by well under a pixel for one frame's motion, finite so that the warp stays finite.
SKY_DEPTH_M = 300.0
CONTEXT_OFFSETS = (-1, 1)  # context[:, 0] is frame t - 1, context[:, 1] frame t + 1
EVAL_CHUNK = 64  # triplets per pose-net forward in an evaluation
_RESOLUTION = re.compile(r"^(\d+)x(\d+)$")


@dataclass
class Triplets:
    """Every triplet ``(t - 1, t, t + 1)`` of one or more drives, in memory.

    Attributes:
        image: ``(M, 3, H, W)`` uint8 target frames. The dataset's [0, 1] floats are ``k / 255`` exactly (an
            8-bit PNG resized in 8 bits), so uint8 holds them losslessly in a quarter of the memory.
        context: ``(M, 2, 3, H, W)`` uint8, frames ``t - 1`` and ``t + 1``.
        K: ``(M, 3, 3)`` float32 intrinsics at ``(H, W)``, pixels.
        context_pose: ``(M, 2, 4, 4)`` float32 true ``T_target_to_context`` (target-camera points to the
            context camera's), metres.
        depth: ``(M, 1, H, W)`` float32 depth of the target, metres.
        drives: ``(folder, start, stop)``: the rows ``start:stop`` are one drive's targets in frame order.
    """

    image: torch.Tensor
    context: torch.Tensor
    K: torch.Tensor
    context_pose: torch.Tensor
    depth: torch.Tensor
    drives: list[tuple[str, int, int]]

    def __len__(self) -> int:
        return int(self.image.shape[0])

    @staticmethod
    def cat(parts: Sequence[Triplets]) -> Triplets:
        """The triplets of several drives as one set (drive ranges shifted to their new rows)."""
        drives, offset = [], 0
        for part in parts:
            drives += [(name, start + offset, stop + offset) for name, start, stop in part.drives]
            offset += len(part)
        fields = ("image", "context", "K", "context_pose", "depth")
        return Triplets(**{f: torch.cat([getattr(p, f) for p in parts]) for f in fields}, drives=drives)


# ---------------------------------------------------------------------------------------------- arguments


def parse_resolution(text: str) -> tuple[int, int]:
    """``"256x96"`` -> ``(256, 96)``, width then height, pixels."""
    match = _RESOLUTION.match(str(text).strip())
    if not match or int(match.group(1)) < 1 or int(match.group(2)) < 1:
        raise ValueError(f"resolution {text!r}: give WIDTHxHEIGHT in pixels, e.g. 256x96")
    return int(match.group(1)), int(match.group(2))


def parse_drives(text: str) -> list[int]:
    """``"10,11,12"`` -> ``[10, 11, 12]``: odometry sequence numbers, each once."""
    items = [item.strip() for item in str(text).split(",") if item.strip()]
    if not items or not all(item.isdigit() for item in items):
        raise ValueError(f"drives {text!r}: give odometry sequence numbers separated by commas, e.g. 10,11,12")
    drives = [int(item) for item in items]
    if len(set(drives)) != len(drives):
        raise ValueError(f"drives {text!r}: a drive is given twice")
    return drives


def _argument(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    """An argparse ``type`` from a parser that raises ValueError: argparse then prints the message itself."""

    def convert(text: str) -> Any:
        try:
            return parse(text)
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    convert.__name__ = parse.__name__
    return convert


def _single_drive(text: str) -> int:
    drives = parse_drives(text)
    if len(drives) != 1:
        raise ValueError(f"test drive {text!r}: give one odometry sequence number")
    return drives[0]


def _positive_int(text: str) -> int:
    if not text.strip().isdigit() or int(text) < 1:
        raise ValueError(f"{text!r} is not a positive integer")
    return int(text)


def _positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{text!r} is not a positive number")
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{text!r} is not in [0, 1]")
    return value


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults in the help, except where there is none (required options, ``--threads``)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        return action.help if action.default is None else super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``experiments/pose_probe.py``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=_HelpFormatter)
    parser.add_argument(
        "--world",
        type=Path,
        required=True,
        help="the synthetic world's folder, which holds raw/ (the folder a data config's world_root points at)",
    )
    parser.add_argument(
        "--train",
        type=_argument(parse_drives),
        required=True,
        help="train drives: odometry sequence numbers separated by commas, e.g. 10,11,12 "
        "(sequence n is the raw folder <date>_drive_{n+1:04d}_sync)",
    )
    parser.add_argument(
        "--test",
        type=_argument(_single_drive),
        required=True,
        help="test drive: one odometry sequence number, not among --train",
    )
    parser.add_argument(
        "--depth",
        default="gt",
        help="the target's depth: 'gt' (the world's dense depth PNGs, no depth -> "
        f"{SKY_DEPTH_M:g} m) or the path of a stereo checkpoint (.ckpt) whose disparity is "
        "used; checkpoints are read with superdepth.checkpoint.load_module only",
    )
    parser.add_argument(
        "--resolution",
        type=_argument(parse_resolution),
        default="256x96",
        help="training resolution WIDTHxHEIGHT, pixels",
    )
    parser.add_argument("--steps", type=_argument(_positive_int), default=3000, help="optimiser steps")
    parser.add_argument("--batch", type=_argument(_positive_int), default=8, help="triplets per step")
    parser.add_argument("--lr", type=_argument(_positive_float), default=5e-4, help="Adam learning rate")
    parser.add_argument(
        "--final-lr-factor",
        type=_argument(_fraction),
        default=0.05,
        help="the cosine decay brings the learning rate to this fraction of --lr at the last step",
    )
    parser.add_argument(
        "--flip",
        type=_argument(_fraction),
        default=0.5,
        help="probability of mirroring a triplet and its depth horizontally (cx -> W - 1 - cx)",
    )
    parser.add_argument(
        "--reverse",
        type=_argument(_fraction),
        default=0.5,
        help="probability of swapping the two context frames (t - 1 and t + 1; their true motions swap with them)",
    )
    parser.add_argument(
        "--colour",
        type=_argument(_fraction),
        default=0.5,
        help="probability of a colour change (gamma 0.8-1.2, brightness 0.5-2.0, per-channel gain "
        "0.8-1.2, one draw for the three frames of a triplet, clamped to [0, 1])",
    )
    parser.add_argument(
        "--eval-every",
        type=_argument(_positive_int),
        default=1000,
        help="evaluate every this many steps (and always at the last)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the initial weights, batches and augmentations")
    parser.add_argument(
        "--threads", type=_argument(_positive_int), default=None, help="torch CPU threads (default: torch's own choice)"
    )
    parser.add_argument("--workers", type=int, default=2, help="loader processes while the triplets are read")
    parser.add_argument("--output", type=Path, required=True, help="the JSON file to write")
    return parser


# ---------------------------------------------------------------------------------------------- data


def find_drive(raw_root: str | Path, number: int) -> str:
    """The raw folder ``<date>/<date>_drive_NNNN_sync`` of odometry sequence ``number`` (NNNN = number + 1).

    Raises:
        FileNotFoundError: no such folder in ``raw_root`` (the message lists the drives that exist).
        ValueError: more than one date holds it.
    """
    raw_root = Path(raw_root)
    suffix = f"_drive_{number + 1:04d}_sync"
    found = sorted(p for p in raw_root.glob(f"*/*{suffix}") if p.is_dir())
    if not found:
        present = sorted(p.name for p in raw_root.glob("*/*_drive_*_sync") if p.is_dir())
        raise FileNotFoundError(
            f"drive {number}: no folder raw/<date>/<date>{suffix} in {raw_root} (odometry sequence n is drive "
            f"folder n + 1); the world has {', '.join(present) or 'no drives'}"
        )
    if len(found) > 1:
        raise ValueError(f"drive {number}: several folders match in {raw_root}: {', '.join(map(str, found))}")
    return f"{found[0].parent.name}/{found[0].name}"


def reduce_depth(gt: torch.Tensor, height: int, width: int, far: float = SKY_DEPTH_M) -> torch.Tensor:
    """Dense ground-truth depth ``(B, 1, H_raw, W_raw)`` (metres, 0 = none) at ``(height, width)``.

    Pixels without depth (sky) get ``far``. When the size divides, each block takes its minimum, the nearest
    surface: a mean would invent depths between a foreground edge and what lies behind it. Otherwise nearest
    neighbour, which also never mixes surfaces.
    """
    gt = torch.where(gt > 0, gt, torch.full_like(gt, far))
    raw_height, raw_width = gt.shape[-2:]
    if raw_height % height == 0 and raw_width % width == 0:
        return -F.max_pool2d(-gt, kernel_size=(raw_height // height, raw_width // width))
    return F.interpolate(gt, size=(height, width), mode="nearest")


def load_stereo_module(path: str | Path) -> Any:
    """The ``SuperDepthModule`` of a stereo checkpoint, in eval mode on the CPU.

    Only through :func:`superdepth.checkpoint.load_module`, which reads the file as data (``weights_only``) and
    refuses anything else with a :class:`~superdepth.checkpoint.CheckpointError`.
    """
    module, _ = load_module(path, map_location="cpu")
    if not callable(getattr(module, "predict_disparity", None)):
        raise CheckpointError(f"checkpoint {path}: its model has no predict_disparity; give a stereo checkpoint")
    module.eval()
    return module


def stereo_depth(
    module: Any,
    image: torch.Tensor,
    K: torch.Tensor,
    baseline: torch.Tensor,
    disparity_offset: torch.Tensor | float = 0.0,
) -> torch.Tensor:
    """Depth ``(B, 1, H, W)`` (metres) of ``image`` ``(B, 3, H, W)`` from a stereo module's disparity.

    The disparity (a fraction of width) is resized bilinearly to ``(H, W)`` before the conversion, as the pose
    stage does (``SuperDepthModule._pose_loss``); ``K`` ``(B, 3, 3)`` is at ``(H, W)``, ``baseline`` ``(B,)``
    metres, ``disparity_offset`` the pair's ``(cx_right - cx_left) / W``, a float or ``(B,)``.
    """
    height, width = image.shape[-2:]
    with torch.no_grad():
        disparity = module.predict_disparity(image).float()
    if disparity.shape[-2:] != (height, width):
        disparity = F.interpolate(disparity, size=(height, width), mode="bilinear", align_corners=False)
    offset = disparity_offset.float() if torch.is_tensor(disparity_offset) else disparity_offset
    return disparity_to_depth(disparity, K[:, 0, 0].float(), baseline.float(), width, disparity_offset=offset)


def _check_stereo_resolution(module: Any, path: str | Path, width: int, height: int) -> None:
    """Refuse a training size the stereo net cannot take (DispNet: multiples of 32) before anything is loaded;
    warn when it is not the size the checkpoint was trained at (the net sees the training-size images)."""
    try:
        with torch.no_grad():
            module.predict_disparity(torch.zeros(1, 3, height, width))
    except ValueError as error:
        raise ValueError(f"--resolution {width}x{height} does not fit the stereo checkpoint {path}: {error}") from None
    data = (getattr(module, "run_config", None) or {}).get("data") or {}
    trained = (data.get("width"), data.get("height"))
    if None not in trained and trained != (width, height):
        log.warning(
            "the stereo checkpoint %s was trained at %sx%s; its depth at %dx%d may be worse than there",
            path,
            *trained,
            width,
            height,
        )


def _to_uint8(images: torch.Tensor) -> torch.Tensor:
    return images.mul(255.0).round_().to(torch.uint8)


def _frames(raw_root: Path, folder: str) -> list[int]:
    """Frame indices of a drive's left colour images (image_02)."""
    directory = raw_root / folder / "image_02" / "data"
    frames = sorted(
        int(p.stem) for p in directory.glob("*") if p.stem.isdigit() and p.suffix.lower() in (".png", ".jpg", ".jpeg")
    )
    if len(frames) < 3:
        raise ValueError(f"{directory}: {len(frames)} images; a drive needs at least 3 for a triplet")
    return frames


def load_triplets(
    raw_root: str | Path, folder: str, width: int, height: int, stereo: Any = None, workers: int = 0
) -> Triplets:
    """Every triplet of one raw drive folder at ``width x height``, through ``KittiRawDataset``.

    Targets are the drive's frames but its first and last (they lack a context frame). The depth is the
    world's dense ground truth (:func:`reduce_depth`) when ``stereo`` is ``None``, else the stereo module's
    (:func:`stereo_depth`).
    """
    raw_root = Path(raw_root)
    targets = _frames(raw_root, folder)[1:-1]
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in ("image", "context", "K", "context_pose", "depth")}
    with tempfile.TemporaryDirectory(prefix="pose_probe_") as scratch:
        split = Path(scratch) / f"{folder.replace('/', '_')}.txt"
        split.write_text("".join(f"{folder} {frame} l\n" for frame in targets))
        dataset = KittiRawDataset(
            raw_root,
            split,
            height=height,
            width=width,
            context_offsets=CONTEXT_OFFSETS,
            gt="dense_png" if stereo is None else None,
            poses=True,
        )
        loader = DataLoader(dataset, batch_size=32, num_workers=workers, collate_fn=collate_samples)
        for batch in loader:
            if stereo is None:
                depth = reduce_depth(batch["gt_depth"], height, width)
            else:
                depth = stereo_depth(
                    stereo, batch["image"], batch["K"], batch["baseline"], batch.get("disparity_offset", 0.0)
                )
            parts["image"].append(_to_uint8(batch["image"]))
            parts["context"].append(_to_uint8(batch["context"]))
            parts["K"].append(batch["K"].float())
            parts["context_pose"].append(batch["context_pose"].float())
            parts["depth"].append(depth.float())
    data = {k: torch.cat(v) for k, v in parts.items()}
    return Triplets(**data, drives=[(folder, 0, len(data["image"]))])


# ---------------------------------------------------------------------------------------------- training


def learning_rate(step: int, steps: int, lr: float, final_factor: float) -> float:
    """Cosine decay from ``lr`` to ``final_factor * lr`` at step ``steps`` (steps count from 1)."""
    return lr * (final_factor + (1.0 - final_factor) * 0.5 * (1.0 + math.cos(math.pi * step / steps)))


def training_batch(
    data: Triplets,
    index: torch.Tensor,
    generator: torch.Generator,
    flip: float = 0.0,
    reverse: float = 0.0,
    colour: Any = None,
) -> dict[str, torch.Tensor]:
    """The augmented batch of rows ``index``: ``image`` ``(B, 3, H, W)`` and ``context`` ``(B, 2, 3, H, W)`` in
    [0, 1], ``depth`` ``(B, 1, H, W)`` metres, ``K`` ``(B, 3, 3)``.

    In this order, each per triplet with its probability: the mirror (:func:`~superdepth.data.transforms.
    mirror_sample`: all frames and the depth flipped, ``cx -> W - 1 - cx``), the colour change (``colour``, a
    :class:`~superdepth.data.transforms.ColourAugmentation`, one draw for the three frames), and the reversal
    of the two context frames (the pose net then sees the drive backwards; the loss pairs each context frame
    with its own predicted motion, so nothing else changes).
    """
    batch = {
        "image": data.image[index].float().div_(255.0),
        "context": data.context[index].float().div_(255.0),
        "depth": data.depth[index].clone(),
        "K": data.K[index].clone(),
    }
    size = len(index)
    if flip > 0:
        chosen = torch.rand(size, generator=generator) < flip
        if chosen.any():
            # mirror_sample flips gt_depth as it flips images: the depth travels under that key.
            mirrored = mirror_sample(
                {
                    "image": batch["image"][chosen],
                    "context": batch["context"][chosen],
                    "gt_depth": batch["depth"][chosen],
                    "K": batch["K"][chosen],
                }
            )
            for key, source in (("image", "image"), ("context", "context"), ("depth", "gt_depth"), ("K", "K")):
                batch[key][chosen] = mirrored[source]
    if colour is not None:
        batch.update(colour({"image": batch["image"], "context": batch["context"]}, generator=generator))
    if reverse > 0:
        chosen = torch.rand(size, generator=generator) < reverse
        batch["context"][chosen] = batch["context"][chosen].flip(1)
    return batch


# ---------------------------------------------------------------------------------------------- evaluation


def predict_motions(net: torch.nn.Module, data: Triplets) -> torch.Tensor:
    """``(M, 4, 4)`` float64 predicted ``T_t_to_t+1`` of every triplet (pose net in eval mode, no augmentation)."""
    was_training = net.training
    net.eval()
    out = []
    with torch.no_grad():
        for start in range(0, len(data), EVAL_CHUNK):
            image = data.image[start : start + EVAL_CHUNK].float().div_(255.0)
            context = data.context[start : start + EVAL_CHUNK].float().div_(255.0)
            out.append(net(image, context).transforms[:, 1].double())
    net.train(was_training)
    return torch.cat(out)


def _trajectory_scores(forward: torch.Tensor, true_forward: torch.Tensor) -> dict[str, Any]:
    """Devkit t_rel / r_rel of the trajectory chained from ``(S, 4, 4)`` motions ``T_t_to_t+1`` of one drive."""
    # chain_relative_poses takes inv(P_t) @ P_{t+1}, camera t+1 to camera t: the inverse of T_t_to_t+1.
    predicted = chain_relative_poses(invert_pose(forward)).numpy()
    truth = chain_relative_poses(invert_pose(true_forward)).numpy()
    length = float(np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1).sum())
    lengths = [v for v in KITTI_SEGMENT_LENGTHS if v < length]
    scores: dict[str, Any] = {"length_m": length, "t_rel": None, "r_rel": None, "num_segments": 0}
    if lengths:
        errors = kitti_odometry_errors(truth, predicted, lengths=lengths)
        scores.update(t_rel=errors["t_rel"], r_rel=errors["r_rel"], num_segments=errors["num_segments"])
    return scores


def motion_scores(forward: torch.Tensor, data: Triplets) -> dict[str, Any]:
    """Scores of predicted ``(M, 4, 4)`` motions ``T_t_to_t+1`` against ``data.context_pose[:, 1]``.

    Returns ``t_err_m`` (mean translation error), ``t_norm_m`` (mean true translation), ``r_err_deg`` (mean angle
    of ``inv(predicted) @ true``), ``drives`` (per drive ``length_m``, ``t_rel`` %, ``r_rel`` deg / 100 m,
    ``num_segments``; the trajectory of frames 1 .. N-1, the targets' forward motions chained, in camera 2's
    frame) and ``t_rel`` / ``r_rel``, the unweighted means over the drives that had a segment (``None`` if none).
    """
    forward = forward.double()
    true = data.context_pose[:, 1].double()
    t_err = (forward[:, :3, 3] - true[:, :3, 3]).norm(dim=-1)
    residual = invert_pose(forward) @ true
    # |log q| is half the rotation angle.
    r_err = torch.rad2deg(2.0 * matrix_to_log_quaternion(residual[:, :3, :3]).norm(dim=-1))
    drives = {name: _trajectory_scores(forward[start:stop], true[start:stop]) for name, start, stop in data.drives}
    scored = [d for d in drives.values() if d["t_rel"] is not None]
    return {
        "triplets": len(data),
        "t_err_m": float(t_err.mean()),
        "t_norm_m": float(true[:, :3, 3].norm(dim=-1).mean()),
        "r_err_deg": float(r_err.mean()),
        "t_rel": float(np.mean([d["t_rel"] for d in scored])) if scored else None,
        "r_rel": float(np.mean([d["r_rel"] for d in scored])) if scored else None,
        "drives": drives,
    }


def constant_velocity_scores(train: Triplets, others: dict[str, Triplets]) -> dict[str, Any]:
    """The constant-velocity baseline: the mean true motion of ``train``'s triplets
    (:func:`superdepth.evaluation.constant_velocity.mean_motion`) predicted at every triplet of each of ``others``.

    Unlike ``superdepth-eval task=odometry`` (camera 0's poses files, every step of the train sequences), the
    motion is camera 2's over the train triplets' steps, the frame and steps the probe scores in.
    """
    relative = invert_pose(train.context_pose[:, 1].double())  # camera t+1 to camera t
    motion = torch.from_numpy(mean_motion(relative.numpy()))
    forward = invert_pose(motion)
    angle = float(torch.rad2deg(2.0 * matrix_to_log_quaternion(motion[:3, :3]).norm()))
    return {
        "motion": {
            "matrix": motion.tolist(),
            "speed_m_per_frame": float(motion[:3, 3].norm()),
            "rotation_angle_deg": angle,
            "steps": len(train),
        },
        **{name: motion_scores(forward.expand(len(data), 4, 4), data) for name, data in others.items()},
    }


def _line(name: str, scores: dict[str, Any]) -> str:
    def number(value: float | None) -> str:
        return "-" if value is None else f"{value:.2f}"

    return (
        f"{name}: t {scores['t_err_m']:.3f}/{scores['t_norm_m']:.3f} m r {scores['r_err_deg']:.3f} deg "
        f"t_rel {number(scores['t_rel'])} % r_rel {number(scores['r_rel'])} deg/100m"
    )


# ---------------------------------------------------------------------------------------------- the run


def _write_json_atomic(path: Path, content: dict[str, Any]) -> None:
    """Write ``content`` to ``path`` through a temporary file in the same folder and a rename, so that the file
    is either the old one or the whole new one."""
    scratch = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        scratch.write_text(json.dumps(content, indent=2) + "\n")
        os.replace(scratch, path)
    finally:
        scratch.unlink(missing_ok=True)


def run(args: argparse.Namespace, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Load, train, evaluate and write ``args.output``; returns the JSON's content.

    Raises:
        FileNotFoundError: no world / raw folder, or a drive is not in it.
        ValueError: bad drives (the test drive among the train drives) or data.
        superdepth.checkpoint.CheckpointError: ``--depth`` is not a readable superdepth checkpoint.
        superdepth.system.NonFiniteLossError: the loss became NaN / infinite (the step is named).
    """
    started = time.perf_counter()
    width, height = args.resolution
    if args.test in args.train:
        raise ValueError(f"drive {args.test} is both a train drive and the test drive")
    world = Path(args.world).expanduser()
    if not world.is_dir():
        raise FileNotFoundError(f"--world {world}: no such folder")
    raw_root = world / "raw"
    if not raw_root.is_dir():
        raise FileNotFoundError(
            f"--world {world}: no raw/ folder in it; give the synthetic world's folder (a data "
            f"config's world_root), which holds raw/"
        )
    # Every cheap check before the minutes of loading: the drives, the checkpoint, the output folder.
    folders = {n: find_drive(raw_root, n) for n in [*args.train, args.test]}
    stereo = None if args.depth == "gt" else load_stereo_module(args.depth)
    if stereo is not None:
        _check_stereo_resolution(stereo, args.depth, width, height)
    output = Path(args.output).expanduser()
    output.parent.mkdir(parents=True, exist_ok=True)
    if args.threads is not None:
        torch.set_num_threads(args.threads)

    load_started = time.perf_counter()
    train = Triplets.cat([load_triplets(raw_root, folders[n], width, height, stereo, args.workers) for n in args.train])
    test = load_triplets(raw_root, folders[args.test], width, height, stereo, args.workers)
    load_time = time.perf_counter() - load_started
    print(f"loaded {len(train)} train / {len(test)} test triplets at {width}x{height} in {load_time:.1f}s", flush=True)
    baseline = constant_velocity_scores(train, {"train": train, "test": test})
    print(f"constant velocity | {_line('train', baseline['train'])} | {_line('test', baseline['test'])}", flush=True)

    torch.manual_seed(args.seed)
    net = PoseNet(num_context=2)
    loss_fn = MultiViewLoss(alpha=0.05)
    optimizer = torch.optim.Adam(net.parameters(), lr=args.lr)
    colour = ColourAugmentation(probability=args.colour) if args.colour > 0 else None
    generator = torch.Generator().manual_seed(args.seed)
    records: list[dict[str, Any]] = []
    losses: list[float] = []
    train_started = time.perf_counter()
    net.train()
    for step in range(1, args.steps + 1):
        lr = learning_rate(step, args.steps, args.lr, args.final_lr_factor)
        for group in optimizer.param_groups:
            group["lr"] = lr
        index = torch.randint(0, len(train), (args.batch,), generator=generator)
        batch = training_batch(train, index, generator, args.flip, args.reverse, colour)
        poses = net(batch["image"], batch["context"])
        loss, terms = loss_fn(batch["image"], batch["context"], batch["depth"], poses.transforms, batch["K"])
        if not torch.isfinite(loss):
            listing = ", ".join(f"{k}={float(v):.4g}" for k, v in sorted(terms.items()))
            raise NonFiniteLossError(
                f"non-finite training loss at step {step}: {listing}; the optimiser was not "
                f"stepped. Lower --lr or check the depth (--depth {args.depth})"
            )
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        if step % args.eval_every == 0 or step == args.steps:
            elapsed = time.perf_counter() - train_started
            record = {
                "step": step,
                "lr": lr,
                "train_loss": float(np.mean(losses)),
                "elapsed_s": round(elapsed, 1),
                "train": motion_scores(predict_motions(net, train), train),
                "test": motion_scores(predict_motions(net, test), test),
            }
            records.append(record)
            losses = []
            print(
                f"step {step}/{args.steps} loss {record['train_loss']:.4f} lr {lr:.2e} {elapsed:.0f}s | "
                f"{_line('train', record['train'])} | {_line('test', record['test'])}",
                flush=True,
            )

    arguments = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    arguments["resolution"] = f"{width}x{height}"
    given = list(argv) if argv is not None else sys.argv[1:]
    result = {
        "tool": "pose_probe",
        "command": shlex.join(["python", "experiments/pose_probe.py", *given]),
        "arguments": arguments,
        "model": {
            "pose_net": "PoseNet(num_context=2)",
            "loss": "MultiViewLoss(alpha=0.05)",
            "optimizer": "Adam",
            "schedule": "cosine to final_lr_factor",
        },
        "data": {
            "world": str(world),
            "resolution": [width, height],
            "depth": "gt" if stereo is None else str(args.depth),
            "sky_depth_m": SKY_DEPTH_M,
            "train": [
                {"sequence": f"{n:02d}", "drive": folders[n], "triplets": stop - start}
                for n, (_, start, stop) in zip(args.train, train.drives)
            ],
            "test": {"sequence": f"{args.test:02d}", "drive": folders[args.test], "triplets": len(test)},
        },
        "units": {
            "t_err_m": "m",
            "t_norm_m": "m",
            "r_err_deg": "deg",
            "t_rel": "%",
            "r_rel": "deg / 100 m",
            "train_loss": "mean MultiViewLoss of the steps since the previous evaluation",
        },
        "constant_velocity": baseline,
        "records": records,
        "final": {"step": records[-1]["step"], "train": records[-1]["train"], "test": records[-1]["test"]},
        "load_time_s": round(load_time, 1),
        "train_time_s": round(time.perf_counter() - train_started, 1),
        "wall_time_s": round(time.perf_counter() - started, 1),
    }
    _write_json_atomic(output, result)
    print(f"written: {output}", flush=True)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``experiments/pose_probe.py``; returns the exit status."""
    args = build_parser().parse_args(argv)
    configure_logging()
    try:
        run(args, argv)
    except (CheckpointError, NonFiniteLossError, ValueError, FileNotFoundError) as error:
        log.error("pose_probe: %s", error)
        return 1
    return 0
