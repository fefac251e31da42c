"""``KittiDataModule``: KITTI raw / odometry (or the synthetic world written in the same layouts) as batches.

Batch contract (a plain dict; ``B`` batch, ``N`` context frames, ``H x W`` the training resolution):

====================  =====================  =======  ============================================================
key                   shape                  dtype    meaning
====================  =====================  =======  ============================================================
``image``             (B, 3, H, W)           float32  target view in [0, 1] (left camera, or the mirrored right one)
``stereo``            (B, 3, H, W)           float32  its stereo partner, always to its right:
                                                      ``image(x) ~ stereo(x - d W)`` (``stereo_warp`` right_to_left)
``context``           (B, N, 3, H, W)        float32  target camera at frames ``frame + context_offsets[i]``
``context_stereo``    (B, N, 3, H, W)        float32  partner camera at those frames (when configured / flipping)
``K``                 (B, 3, 3)              float32  intrinsics at H x W, pixels (pixel centres at integers)
``baseline``          (B,)                   float32  stereo baseline from calibration, metres
``disparity_offset``  (B,)                   float32  ``(cx_right - cx_left) / W`` of the pair (0 for KITTI): depth is
                                                      ``fx B / ((d + disparity_offset) W)``
``pose``              (B, 4, 4)              float32  target camera -> world (where the layout has poses)
``context_pose``      (B, N, 4, 4)           float32  target camera -> context camera, ``T_target_to_source`` of
                                                      ``view_warp`` (where the layout has poses and N > 0)
``gt_depth``          (B, 1, Hg, Wg)         float32  evaluation splits: GT depth at the raw resolution, metres,
                                                      0 = none, zero-padded to the largest in the batch
``gt_size``           (B, 2)                 int64    (height, width) of each unpadded ``gt_depth``
``drive``             list of B str                   split folder (``<date>/<drive>_sync`` or sequence ``"09"``)
``frame``             (B,)                   int64    frame index of the target
``camera``            (B,)                   int64    KITTI camera the target image comes from (2 or 3)
``mirrored``          (B,)                   bool     the target image is mirrored (flip, or an ``r`` split line)
``index``             (B,)                   int64    0-based entry of the split file (row of an exported GT)
====================  =====================  =======  ============================================================

Keys that a dataset does not provide are absent (never ``None``). Poses come from ``poses/XX.txt`` (odometry,
sequences 00-10) or OXTS packets (raw, when present). Raw sizes vary (375x1242, 370x1224, 374x1238,
376x1241), hence the padding of ``gt_depth``: crop each to ``gt_size`` before resizing a prediction to it.

Augmentation: the flip-with-swap is drawn per sample in the loader workers (``augment.flip_probability``;
``augment.flip_mode=mirror`` mirrors without the swap, for the temporal loss alone);
Godard's colour augmentation runs on the device batch in :meth:`KittiDataModule.on_after_batch_transfer`,
during training only, with one draw per sample shared by all its views. Both images that the photometric
loss compares are augmented alike (as in Godard et al. 2017).
"""

from __future__ import annotations

import logging
import os
import random
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lightning.pytorch import LightningDataModule
from torch.utils.data import DataLoader, Dataset
from torch.utils.data._utils.collate import default_collate

from superdepth.config import per_process_batch_size
from superdepth.data.kitti.frames import FLIP_MODES, README_HINT, StereoFrameDataset
from superdepth.data.kitti.odometry import KittiOdometryDataset
from superdepth.data.kitti.raw import KittiRawDataset, require_root
from superdepth.data.resized_cache import ResizedImageCache
from superdepth.data.sampling import EpochSampler
from superdepth.data.stereo_folder.dataset import StereoFolderDataset, read_sequence_split
from superdepth.data.stereo_folder.layout import StereoFolderLayout
from superdepth.data.synthetic import ensure_world
from superdepth.data.transforms import ColourAugmentation
from superdepth.data.view_cache import ViewCache
from superdepth.errors import ConfigError

__all__ = ["KittiDataModule", "collate_samples", "seed_worker"]

log = logging.getLogger(__name__)

LAYOUTS = ("raw", "odometry", "stereo_folder")


def collate_samples(samples: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Stack samples into a batch; ``gt_depth`` maps of different sizes are zero-padded, sizes in ``gt_size``."""
    if not samples:
        raise ValueError("collate_samples needs at least one sample")
    keys = set(samples[0])
    for sample in samples[1:]:
        if set(sample) != keys:
            raise ValueError(f"samples of one batch must share their keys, got {sorted(keys)} and {sorted(sample)}")
    batch = default_collate([{k: v for k, v in s.items() if k != "gt_depth"} for s in samples])
    if "gt_depth" in keys:
        sizes = torch.tensor([tuple(s["gt_depth"].shape[-2:]) for s in samples], dtype=torch.int64)
        height, width = (int(v) for v in sizes.max(dim=0).values)
        padded = torch.zeros(len(samples), 1, height, width, dtype=torch.float32)
        for i, sample in enumerate(samples):
            h, w = sample["gt_depth"].shape[-2:]
            padded[i, :, :h, :w] = sample["gt_depth"]
        batch["gt_depth"] = padded
        batch["gt_size"] = sizes
    return batch


def seed_worker(worker_id: int) -> None:
    """Seed numpy and ``random`` in a loader worker from torch's per-worker seed (from the loader's generator)."""
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)


class KittiDataModule(LightningDataModule):
    """KITTI raw (Eigen splits) or odometry data for training, validation, testing and prediction.

    Batches follow the contract in this module's docstring. Configured from ``conf/data/*.yaml``.

    Args:
        layout: ``"raw"`` (split files in the common format), ``"odometry"`` (sequences or odometry splits) or
            ``"stereo_folder"`` (a rectified recording of any camera, :mod:`superdepth.data.stereo_folder`).
        root: raw root (holds ``<date>`` folders), odometry root (holds ``sequences/``, ``poses/``), or the
            stereo folder's root (holds ``<sequence>/left``, ``right``, ``calib.yaml``).
        split_dir: folder of the split files (raw layout; optional for odometry splits).
        train_split, val_split, test_split, predict_split: split file names in ``split_dir`` (``predict_split``
            defaults to ``test_split``); ``None`` disables a stage.
        train_sequences, val_sequences, test_sequences: odometry layout: sequences instead of split files.
            stereo_folder: the sequence folders of each stage; ``train_sequences=None`` is every sequence not in
            the others, ``val_sequences=None`` the test sequences (the train ones where there are none).
        height, width: training resolution, pixels.
        batch_size: the total training batch, over all processes: each of a DDP run's ``W`` processes loads
            ``batch_size / W`` samples per step (``ConfigError`` where ``W`` does not divide it), so a config
            trains with the batch it states whatever the number of GPUs. ``eval_batch_size``: per process, for
            val / test / predict (default ``batch_size``).
        num_workers, pin_memory, persistent_workers: DataLoader settings (persistence only with workers).
        context_offsets: temporal context of training / validation samples, e.g. ``[]`` or ``[-1, 1]``.
        test_context_offsets: context of test / predict samples (e.g. ``[1]`` to evaluate a pose network).
        context_stereo: load the stereo partner of each context frame.
        edge_policy: ``"drop"`` or ``"clamp"`` samples whose context falls outside their drive.
        gt: ground truth of validation and test samples: ``"velodyne"``, ``"dense_png"``, a ``.npz`` path
            (from ``superdepth-export-gt``; used for the test split) or ``None``; stereo_folder: ``"auto"`` (the
            sequences' ``gt/`` where every sequence of the stage has one), ``"folder"`` (required) or ``None``.
        vel_depth: velodyne GT as velodyne x (standard) or camera z.
        dense_gt_root: KITTI depth-benchmark root for ``gt="dense_png"``.
        augment: ``{"flip_probability": p, "flip_mode": "swap" | "mirror", "colour": {"probability", "gamma",
            "brightness", "colour"} | None}`` (``flip_mode``: see ``StereoFrameDataset``).
        world: synthetic world settings (keyword arguments of ``ensure_world``); when given, ``prepare_data``
            renders the world into ``world_root`` on first use and reuses it after.
        world_root: where the synthetic world lives.
        seed: base seed of the loader generators (offset by the global rank).
        validate: check every referenced file when the datasets are built.
        rectification_check, rectification_tolerance_px: stereo_folder: measure the vertical offset of a few
            pairs per sequence and refuse a recording above the tolerance (pixels).
        view_cache_mb: training and validation datasets keep up to this many MiB of decoded, resized views in each
            loading process (every loader worker holds its own; they last across epochs with persistent workers).
            0 decodes every image each time. The samples are identical either way.
        resized_cache: training and validation datasets read their images from a cache of copies resized to
            ``height x width`` on disk (:mod:`superdepth.data.resized_cache`): made by :meth:`prepare_data` (rank 0,
            with a progress bar), where missing re-made by the loaders, and re-made for a source whose byte size or
            mtime changed. The samples are identical either way.
        resized_cache_dir: the cache's folder; each data root and resolution gets its own folder inside it.
    """

    def __init__(
        self,
        layout: str = "raw",
        root: str | Path = "",
        split_dir: str | Path | None = None,
        train_split: str | None = "train_files.txt",
        val_split: str | None = "val_files.txt",
        test_split: str | None = "test_files.txt",
        predict_split: str | None = None,
        train_sequences: Sequence[str] | None = None,
        val_sequences: Sequence[str] | None = None,
        test_sequences: Sequence[str] | None = None,
        height: int = 384,
        width: int = 1024,
        batch_size: int = 8,
        eval_batch_size: int | None = None,
        num_workers: int = 4,
        pin_memory: bool = True,
        persistent_workers: bool = True,
        context_offsets: Sequence[int] = (),
        test_context_offsets: Sequence[int] = (),
        context_stereo: bool = False,
        edge_policy: str = "drop",
        gt: str | None = "velodyne",
        vel_depth: bool = True,
        dense_gt_root: str | Path | None = None,
        augment: Mapping[str, Any] | None = None,
        world: Mapping[str, Any] | None = None,
        world_root: str | Path | None = None,
        seed: int = 0,
        validate: bool = True,
        view_cache_mb: float = 0,
        rectification_check: bool = True,
        rectification_tolerance_px: float = 1.0,
        resized_cache: bool = False,
        resized_cache_dir: str | Path | None = None,
    ):
        super().__init__()
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        if batch_size <= 0 or (eval_batch_size is not None and eval_batch_size <= 0):
            raise ValueError(f"batch sizes must be positive, got {batch_size} and {eval_batch_size}")
        if num_workers < 0:
            raise ValueError(f"num_workers must be >= 0, got {num_workers}")
        if world is not None and world_root is None:
            raise ValueError("world (synthetic world settings) needs world_root, the folder to render it into")
        if not str(root):
            raise ValueError(f"root must name the data folder. {README_HINT}")
        self.layout = layout
        self.root = Path(root).expanduser()
        self.split_dir = Path(split_dir).expanduser() if split_dir is not None else None
        self.splits = {
            "train": train_split,
            "val": val_split,
            "test": test_split,
            "predict": predict_split or test_split,
        }
        self.sequences = {
            "train": train_sequences,
            "val": val_sequences,
            "test": test_sequences,
            "predict": test_sequences,
        }
        self.height, self.width = int(height), int(width)
        self.batch_size = int(batch_size)
        self.eval_batch_size = int(eval_batch_size) if eval_batch_size is not None else self.batch_size
        self.num_workers = int(num_workers)
        self.pin_memory = bool(pin_memory)
        self.persistent_workers = bool(persistent_workers) and self.num_workers > 0
        self.context_offsets = tuple(int(o) for o in context_offsets)
        self.test_context_offsets = tuple(int(o) for o in test_context_offsets)
        self.context_stereo = bool(context_stereo)
        self.edge_policy = edge_policy
        self.gt = None if gt in (None, "none", "null") else str(gt)
        self.vel_depth = bool(vel_depth)
        self.dense_gt_root = dense_gt_root
        augment = dict(augment or {})
        self.flip_probability = float(augment.get("flip_probability", 0.5))
        self.flip_mode = str(augment.get("flip_mode", "swap"))
        if self.flip_mode not in FLIP_MODES:
            raise ValueError(f"data.augment.flip_mode must be one of {FLIP_MODES}, got {self.flip_mode!r}")
        colour = augment.get("colour", {})
        self.colour_augmentation = (
            None
            if colour is None
            else ColourAugmentation(
                gamma_range=tuple(colour.get("gamma", (0.8, 1.2))),
                brightness_range=tuple(colour.get("brightness", (0.5, 2.0))),
                colour_range=tuple(colour.get("colour", (0.8, 1.2))),
                probability=float(colour.get("probability", 0.5)),
            )
        )
        self.world = dict(world) if world is not None else None
        self.world_root = Path(world_root).expanduser() if world_root is not None else None
        self.seed = int(seed)
        self._colour_generator: torch.Generator | None = None  # per process, made at the first multi-process batch
        self.validate = bool(validate)
        self.rectification_check = bool(rectification_check)
        self.rectification_tolerance_px = float(rectification_tolerance_px)
        self.view_cache_mb = ViewCache(view_cache_mb, key="data.view_cache_mb").budget_mb  # checked there
        if self.view_cache_mb > 0 and self.num_workers > 0 and not self.persistent_workers:
            log.warning(
                "data.view_cache_mb=%g with data.persistent_workers=false: every epoch starts new loader workers "
                "with empty caches, so the cache saves nothing across epochs",
                self.view_cache_mb,
            )
        if not isinstance(resized_cache, bool):
            raise ConfigError(f"data.resized_cache must be true or false, got {resized_cache!r}")
        if resized_cache and not resized_cache_dir:
            raise ConfigError("data.resized_cache=true needs data.resized_cache_dir, the folder to keep the images in")
        self.resized_cache = resized_cache
        self.resized_cache_dir = Path(resized_cache_dir).expanduser() if resized_cache_dir else None
        self.datasets: dict[str, Dataset] = {}
        self._resume_batches = 0
        self._resume_layout: tuple[int, int] | None = None  # (per-process batch, processes) of the checkpoint

    @property
    def has_depth_gt(self) -> bool:
        """Whether validation and test samples carry ``gt_depth`` (the odometry layout never does; a stereo
        folder where its test sequences have ``gt/``, or its validation ones when it has no test sequences)."""
        if self.layout == "stereo_folder":
            return self._stereo_folder_gt("test" if self._stereo_sequences()["test"] else "val") is not None
        return self.layout != "odometry" and self.gt is not None

    def _stereo_sequences(self) -> dict[str, list[str]]:
        """The stereo folder's sequences per stage (class docstring: the defaults of ``*_sequences=None``)."""
        test = [str(s) for s in self.sequences["test"] or []]
        val = [str(s) for s in self.sequences["val"]] if self.sequences["val"] is not None else list(test)
        if self.sequences["train"] is not None:
            train = [str(s) for s in self.sequences["train"]]
        else:
            held_out = set(val) | set(test)
            train = [s for s in StereoFolderLayout(self.root).sequence_names() if s not in held_out]
        if not val:
            val = list(train)
        return {"train": train, "val": val, "test": test, "predict": test}

    def _stereo_folder_gt(self, stage: str, names: Sequence[str] | None = None) -> str | None:
        if self.gt is None or stage not in ("val", "test"):
            return None
        if self.gt == "folder":
            return "folder"
        if self.gt != "auto":
            raise ValueError(f"data.gt={self.gt!r}: a stereo folder's ground truth is auto, folder or null")
        layout = StereoFolderLayout(self.root)
        names = self._stereo_sequences()[stage] if names is None else names
        return "folder" if names and all(layout.has_gt(name) for name in names) else None

    # Preparation and datasets.
    def prepare_data(self) -> None:
        """Render the synthetic world on first use (rank 0 only); for KITTI, check that the root exists. With
        ``resized_cache``, make the resized images of the training and validation datasets that are not current."""
        if self.world is not None:
            ensure_world(self.world_root, **self.world)
        require_root(self.root, self._root_name)
        cache = self._resized_image_cache()
        if cache is not None:
            # The datasets are built here only for their file lists and dropped: Lightning runs prepare_data in one
            # process per node, so state kept here would exist on that rank alone (setup builds them everywhere).
            files = set()
            for stage in ("train", "val"):
                dataset = self.build_dataset(stage)
                if dataset is not None:
                    files.update(dataset.image_files())
            cache.build(files, workers=max(1, min(self.num_workers, os.cpu_count() or 1)))

    def _resized_image_cache(self) -> ResizedImageCache | None:
        if not self.resized_cache:
            return None
        return ResizedImageCache(self.resized_cache_dir, self.root, self.width, self.height)

    def _split_path(self, stage: str) -> Path | None:
        name = self.splits[stage]
        if name is None:
            return None
        path = Path(name).expanduser()
        if not path.is_absolute():
            if self.split_dir is None:
                raise ValueError(f"{stage}_split {name!r} is relative but data.split_dir is not set. {README_HINT}")
            path = self.split_dir / path
        if not path.is_file():
            raise FileNotFoundError(
                f"{stage} split file not found: {path}. The project ships no KITTI split files; put the standard "
                f"ones into data.split_dir. {README_HINT}"
            )
        return path

    def build_dataset(self, stage: str) -> StereoFrameDataset | None:
        """The dataset of ``stage`` (``train``, ``val``, ``test``, ``predict``), or ``None`` if not configured."""
        if stage not in self.splits:
            raise ValueError(f"stage must be one of {sorted(self.splits)}, got {stage!r}")
        training = stage == "train"
        eval_gt = self.gt if stage in ("val", "test") else None
        if eval_gt is not None and eval_gt.endswith(".npz") and stage != "test":
            eval_gt = "velodyne"  # an exported file belongs to the test split it was exported from
        options = dict(
            height=self.height,
            width=self.width,
            context_offsets=self.context_offsets if stage in ("train", "val") else self.test_context_offsets,
            context_stereo=self.context_stereo,
            edge_policy=self.edge_policy,
            gt=eval_gt,
            vel_depth=self.vel_depth,
            flip_probability=self.flip_probability if training else 0.0,
            flip_mode=self.flip_mode,
            validate=self.validate,
            view_cache_mb=self.view_cache_mb if stage in ("train", "val") else 0,
            # Test and predict samples are read once per run: caching them would cost a write for each read.
            resized_cache=self._resized_image_cache() if stage in ("train", "val") else None,
        )
        if self.layout == "stereo_folder":
            names, frames = self._stereo_sequences()[stage], None
            label = f"data.{'test' if stage == 'predict' else stage}_sequences"
            # A split file instead of the sequence list, where a split folder is given (the class's KITTI split
            # names are no stereo folder's).
            if self.splits[stage] is not None and self.split_dir is not None:
                split = self._split_path(stage)
                frames, label = read_sequence_split(split), str(split)
                names = list(frames)
            if not names:
                return None
            options["gt"] = self._stereo_folder_gt(stage, names)
            return StereoFolderDataset(
                self.root,
                names,
                label=label,
                frames=frames,
                check_rectification=self.rectification_check and stage == "train",
                rectification_tolerance_px=self.rectification_tolerance_px,
                **options,
            )
        if self.layout == "odometry":
            options.pop("gt")
            options.pop("vel_depth")
            sequences = self.sequences[stage]
            if sequences is not None:
                return KittiOdometryDataset(self.root, sequences=list(sequences), **options)
            split = self._split_path(stage) if self.splits[stage] is not None else None
            return None if split is None else KittiOdometryDataset(self.root, split_file=split, **options)
        split = self._split_path(stage)
        if split is None:
            return None
        return KittiRawDataset(self.root, split, dense_gt_root=self.dense_gt_root, **options)

    @property
    def _root_name(self) -> str:
        return "stereo folder" if self.layout == "stereo_folder" else f"KITTI {self.layout}"

    def setup(self, stage: str | None = None) -> None:
        """Build the datasets a Lightning stage needs (``fit``, ``validate``, ``test``, ``predict``)."""
        require_root(self.root, self._root_name)
        needed = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",), "predict": ("predict",)}
        if stage is not None and stage not in needed:
            raise ValueError(f"stage must be one of {sorted(needed)} or None, got {stage!r}")
        names = needed[stage] if stage is not None else ("train", "val", "test")
        for name in names:
            if name not in self.datasets:
                dataset = self.build_dataset(name)
                if dataset is not None:
                    self.datasets[name] = dataset
                    log.info("%s: %d samples", name, len(dataset))

    # Loaders.
    def _generator(self) -> torch.Generator:
        rank = self.trainer.global_rank if self.trainer is not None else 0
        return torch.Generator().manual_seed(self.seed + 1000 * rank)

    def per_process_batch_size(self, world_size: int) -> int:
        """The training batch of each of ``world_size`` processes: ``batch_size`` (the total) divided evenly."""
        return per_process_batch_size(self.batch_size, world_size)

    def _loader(self, stage: str, shuffle: bool) -> DataLoader:
        if stage not in self.datasets:
            self.setup({"train": "fit", "val": "validate"}.get(stage, stage))
        if stage not in self.datasets:
            raise RuntimeError(f"no {stage} data configured (set data.{stage}_split or data.{stage}_sequences)")
        dataset = self.datasets[stage]
        world_size = self.trainer.world_size if self.trainer is not None else 1
        batch_size = self.per_process_batch_size(world_size) if stage == "train" else self.eval_batch_size
        # A rank's shard holds len / world_size samples: drop a ragged last batch only where it has more than one.
        drop_last = stage == "train" and -(-len(dataset) // world_size) > batch_size
        sampler = EpochSampler(len(dataset), shuffle=shuffle, seed=self.seed, pad=stage == "train")
        if stage == "train" and self._resume_batches:
            if self._resume_layout is not None and self._resume_layout != (batch_size, world_size):
                old_batch, old_world = self._resume_layout
                log.warning(
                    "resumed mid-epoch with %d process(es) of %d samples, but the checkpoint was written with %d of "
                    "%d: the position in this epoch's data order is %d batches of the new size, so the rest of this "
                    "epoch repeats or skips some samples; the epochs after it are exact",
                    world_size, batch_size, old_world, old_batch, self._resume_batches,
                )  # fmt: skip
            batches_per_epoch = len(sampler) // batch_size if drop_last else -(-len(sampler) // batch_size)
            # A checkpoint at the end of an epoch resumes with the next one: nothing to skip.
            if self._resume_batches < batches_per_epoch:
                sampler.skip(self._resume_batches * batch_size)
            self._resume_batches = 0
        return DataLoader(
            dataset,
            batch_size=batch_size,
            sampler=sampler,
            drop_last=drop_last,
            num_workers=self.num_workers,
            # Pinning without a CUDA device only warns; a CPU run ignores the setting.
            pin_memory=self.pin_memory and torch.cuda.is_available(),
            persistent_workers=self.persistent_workers,
            collate_fn=collate_samples,
            worker_init_fn=seed_worker,
            generator=self._generator(),
        )

    # Resumption: the position in the epoch's data order travels in the checkpoint.
    def state_dict(self) -> dict[str, Any]:
        """Training batches processed in the current epoch (the sampler's order is a function of seed and epoch)."""
        trainer = self.trainer
        if trainer is None:
            return {}
        return {
            "train_batches_processed": int(trainer.fit_loop.epoch_loop.batch_progress.current.processed),
            # The batches' size and count of processes: a resume with others cannot find the position exactly.
            "train_batch_per_process": self.per_process_batch_size(trainer.world_size),
            "train_processes": int(trainer.world_size),
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._resume_batches = int(state_dict.get("train_batches_processed", 0))
        layout = (state_dict.get("train_batch_per_process"), state_dict.get("train_processes"))
        self._resume_layout = (int(layout[0]), int(layout[1])) if None not in layout else None

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader("predict", shuffle=False)

    # Device-side augmentation.
    def augment_batch(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Colour-augment a device batch (identical for all views of a sample); a no-op without augmentation."""
        if self.colour_augmentation is None:
            return batch
        return self.colour_augmentation(batch, generator=self._colour_draws())

    def _colour_draws(self) -> torch.Generator | None:
        """The colour draws' generator: ``None`` (torch's global one, seeded by ``seed``) for one process, as
        every run so far trained; one per rank for several, since every rank has the same global seed and would
        draw the same gamma, brightness and colour for its own, different samples."""
        trainer = self.trainer
        if trainer is None or trainer.world_size <= 1:
            return None
        if self._colour_generator is None:
            self._colour_generator = torch.Generator().manual_seed(self.seed + 1000 * trainer.global_rank + 1)
        return self._colour_generator

    def on_after_batch_transfer(self, batch: Any, dataloader_idx: int) -> Any:
        trainer = self.trainer
        if trainer is not None and trainer.training and isinstance(batch, dict) and "image" in batch:
            return self.augment_batch(batch)
        return batch
