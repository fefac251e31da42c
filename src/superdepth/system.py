"""SuperDepthModule: the LightningModule that holds the depth net, the pose net, the losses and the metrics.

Stages (``stage``):

- ``"stereo"``: the depth net alone, trained with ``StereoLoss`` (Eq. 3) on left/right pairs; the left image
  is the target view, the right image the source (docs/conventions.md; a flip-with-swap in the data
  pipeline makes the flipped right image the target).
- ``"pose"``: the stereo loss jointly with ``MultiViewLoss`` (Eq. 8) over temporal context frames (the paper's
  joint optimisation, which keeps the depth net from drifting). Depth for the view synthesis comes from the
  predicted disparity through the known focal length and baseline, so the pose network learns metric
  translations (the paper's point about metrically accurate trajectories). ``freeze_depth=True`` is a
  pose-only mode for fast iteration: the depth net runs without gradients (eval mode, its disparity detached),
  the stereo loss is dropped, and only the pose net is optimised.

Validation and test compute ``DepthMetrics`` (Eigen protocol) against the batch's ground truth, at metric
scale (stereo-trained: no median scaling unless configured).

Everything is configured through Hydra (``conf/model/*.yaml``); the module never reads global state. The
resolved configuration of the run is stored in every checkpoint under ``"superdepth"`` as plain
containers, so a checkpoint is data that ``torch.load(..., weights_only=True)`` reads and that rebuilds the
same model (see :func:`superdepth.checkpoint.load_module`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from typing import Any

import lightning.pytorch as pl
import torch
import torch.nn.functional as F
from torch import nn

from superdepth import __version__, viz
from superdepth.checkpoint import CONFIG_KEY
from superdepth.compilation import compile_modules
from superdepth.frozen_disparity_cache import FrozenDisparityCache
from superdepth.geometry.camera import disparity_to_depth
from superdepth.geometry.warp import autocast_disabled
from superdepth.metrics.depth import DepthMetrics, disparity_to_depth_at_gt_resolution
from superdepth.model_files import load_model
from superdepth.networks.flip import FlipAugmentation

__all__ = ["SuperDepthModule", "NonFiniteLossError", "STAGES"]

log = logging.getLogger(__name__)

STAGES = ("stereo", "pose")
NONFINITE_POLICIES = ("raise", "skip")


def _disparity_offset(batch: Mapping[str, Any]) -> torch.Tensor | float:
    """The batch's ``disparity_offset`` (B,) float32 (``(cx_right - cx_left) / W``), or 0.0 for a batch without one
    (hand-made batches, views that share one K)."""
    offset = batch.get("disparity_offset")
    return 0.0 if offset is None else offset.float()


class NonFiniteLossError(RuntimeError):
    """A training loss became NaN or infinite; raised instead of stepping the optimiser with it."""


class SuperDepthModule(pl.LightningModule):
    """Depth net (+ pose net), losses and metrics for one training stage.

    Args:
        depth_net: maps an image (B, 3, H, W) in [0, 1] to a list of disparity maps, finest first, each
            (B, 1, h_i, w_i) as a fraction of image width.
        stereo_loss: ``StereoLoss``; called as ``stereo_loss(disparities, target, source)``.
        optimizer: a factory ``params -> torch.optim.Optimizer`` (Hydra ``_partial_``).
        scheduler: a factory ``optimizer -> LRScheduler`` stepped once per epoch, or ``None``.
        pose_net: ``PoseNet`` for the pose stage (may be present but unused in the stereo stage).
        multiview_loss: ``MultiViewLoss`` for the pose stage.
        stage: ``"stereo"`` or ``"pose"``.
        flip_augmentation: wrap ``depth_net`` in the differentiable flip-augmentation layer for training
            and evaluation (the paper's FA fine-tune).
        eval_post_process: at validation / test time only, fuse the image and its flip with the same
            blend under ``torch.no_grad`` (Godard's post-processing baseline). Ignored when
            ``flip_augmentation`` is on (the model already fuses).
        metrics: keyword arguments of ``DepthMetrics`` (min_depth, max_depth, crop, median_scaling).
        on_nonfinite: ``"raise"`` stops the run with a message naming the step and the loss terms;
            ``"skip"`` drops the batch (no optimiser step). In DDP, ``"skip"`` is unsafe (ranks would
            disagree on the step) and is refused.
        log_images_every_n_steps: image panels to the logger every N global steps (0 = never).
        channels_last: use the channels_last memory format for the networks and their inputs (faster
            convolutions under bf16 on CPU and on tensor-core GPUs).
        freeze_depth: pose stage only: train the pose net alone on the frozen depth net's disparity (see the
            module docstring); refused in the stereo stage, where nothing would be trained.
        frozen_disparity_cache_mb: with ``freeze_depth``, keep the frozen net's disparity of each training
            sample (dataset index, mirrored) in host memory up to this many MiB and reuse it in later epochs
            (:class:`~superdepth.frozen_disparity_cache.FrozenDisparityCache`); 0 recomputes it every step.
        compile: compile the depth net and the stereo loss with ``torch.compile`` when fitting starts
            (:func:`~superdepth.compilation.compile_modules`: eager, with a warning, where no compiler is present).
            Evaluation and prediction outside ``fit`` stay eager.
    """

    def __init__(
        self,
        depth_net: nn.Module,
        stereo_loss: nn.Module,
        optimizer: Callable[..., torch.optim.Optimizer],
        scheduler: Callable[..., Any] | None = None,
        pose_net: nn.Module | None = None,
        multiview_loss: nn.Module | None = None,
        stage: str = "stereo",
        flip_augmentation: bool = False,
        eval_post_process: bool = False,
        metrics: Mapping[str, Any] | None = None,
        on_nonfinite: str = "raise",
        log_images_every_n_steps: int = 0,
        channels_last: bool = False,
        freeze_depth: bool = False,
        frozen_disparity_cache_mb: float = 2048.0,
        compile: bool = False,
    ) -> None:
        super().__init__()
        if stage not in STAGES:
            raise ValueError(f"model.stage: unknown stage {stage!r}; choose one of {STAGES}")
        if on_nonfinite not in NONFINITE_POLICIES:
            raise ValueError(f"model.on_nonfinite: {on_nonfinite!r} is not one of {NONFINITE_POLICIES}")
        if stage == "pose" and (pose_net is None or multiview_loss is None):
            raise ValueError("model.stage=pose needs model.pose_net and model.multiview_loss to be configured")
        if freeze_depth and stage != "pose":
            raise ValueError("model.freeze_depth=true trains the pose net alone: it needs model.stage=pose")
        self.depth_net = FlipAugmentation(depth_net, enabled=flip_augmentation)
        self.pose_net = pose_net
        self.stereo_loss = stereo_loss
        self.multiview_loss = multiview_loss
        self.stage = stage
        self.eval_post_process = bool(eval_post_process)
        self.optimizer_factory = optimizer
        self.scheduler_factory = scheduler
        self.on_nonfinite = on_nonfinite
        self.log_images_every_n_steps = int(log_images_every_n_steps)
        self.channels_last = bool(channels_last)
        self.freeze_depth = bool(freeze_depth)
        self.compile_requested = bool(compile)
        self.compiled = False
        if self.freeze_depth:
            self.depth_net.requires_grad_(False)
        # Not module state: rebuilt from the frozen net in every fit, never saved with the weights.
        self.frozen_disparity_cache = FrozenDisparityCache(
            frozen_disparity_cache_mb, key="model.frozen_disparity_cache_mb"
        )
        if not self.freeze_depth:
            self.frozen_disparity_cache = FrozenDisparityCache(0)
        # The training calibration (focal length / image width, baseline in metres), recorded from the first
        # training batch and saved with the weights, so a checkpoint alone turns disparity into metric depth.
        self.register_buffer("calibration", torch.zeros(2))
        # With it, the stereo pair's (cx_right - cx_left) / W (a stereo folder's doffs; 0 for KITTI), which
        # depth from disparity needs as well: fx B / ((d + offset) W).
        self.register_buffer("disparity_offset", torch.zeros(()))
        # The training camera's intrinsics as fractions of the image size (fx / W, fy / H, cx / W, cy / H), from
        # the same batch: a point cloud at any size needs the principal point too. Zeros until recorded.
        self.register_buffer("intrinsics", torch.zeros(4))
        self.train_batch_per_process: int | None = None
        metric_kwargs = dict(metrics or {})
        self.val_metrics = DepthMetrics(**metric_kwargs)
        self.test_metrics = DepthMetrics(**metric_kwargs)
        if self.channels_last:
            self.depth_net.to(memory_format=torch.channels_last)
            if self.pose_net is not None:
                self.pose_net.to(memory_format=torch.channels_last)

    def train(self, mode: bool = True) -> SuperDepthModule:
        """Lightning switches the whole module to training mode every epoch; a frozen depth net stays in eval."""
        super().train(mode)
        if self.freeze_depth:
            self.depth_net.eval()
        return self

    # ------------------------------------------------------------------ forward
    def _prepare(self, image: torch.Tensor) -> torch.Tensor:
        return image.contiguous(memory_format=torch.channels_last) if self.channels_last else image

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        """Disparity pyramid (finest first) for ``image`` (B, 3, H, W) in [0, 1]."""
        return self.depth_net(self._prepare(image))

    def predict_disparity(self, image: torch.Tensor) -> torch.Tensor:
        """Finest disparity (B, 1, H', W') as a fraction of width, with test-time post-processing if set."""
        if self.eval_post_process and not self.depth_net.enabled:
            return self.depth_net.post_process(self._prepare(image))[0]
        return self(image)[0]

    # ------------------------------------------------------------------ training
    def objective(self, batch: Mapping[str, Any]) -> tuple[torch.Tensor, dict[str, torch.Tensor], list[torch.Tensor]]:
        """The stage's self-supervised loss of a batch: (loss, named terms, disparity pyramid)."""
        image, source = batch["image"], batch["stereo"]
        if self.freeze_depth:
            disparities = [self._frozen_disparity(batch)]
            pose_loss, pose_terms = self._pose_loss(batch, disparities[0])
            return pose_loss, {f"pose/{k}": v for k, v in pose_terms.items()}, disparities
        disparities = self(image)
        loss, terms = self.stereo_loss(disparities, image, source)
        terms = {f"stereo/{k}": v for k, v in terms.items()}
        if self.stage == "pose":
            pose_loss, pose_terms = self._pose_loss(batch, disparities[0])
            loss = loss + pose_loss
            terms.update({f"pose/{k}": v for k, v in pose_terms.items()})
        return loss, terms, disparities

    def _frozen_disparity(self, batch: Mapping[str, Any]) -> torch.Tensor:
        """Finest disparity of the frozen depth net; in training, cached samples are not recomputed.

        The frozen net runs in eval mode, where every sample's disparity depends on that sample alone, so the
        samples missing from the cache can run as a smaller batch of their own.
        """
        image = batch["image"]
        cache = self.frozen_disparity_cache
        # Only training samples are cached: validation indices count another dataset's samples.
        if not (self.training and cache.enabled and "index" in batch and "mirrored" in batch):
            with torch.no_grad():
                return self(image)[0].detach()
        keys = cache.keys(batch["index"], batch["mirrored"])
        rows = cache.lookup(keys)
        missing = [i for i, row in enumerate(rows) if row is None]
        if missing:
            with torch.no_grad():
                computed = self(image[missing])[0].detach()
            cache.store([keys[i] for i in missing], computed)
            for i, row in zip(missing, computed):
                rows[i] = row
        return torch.stack([row.to(image.device) for row in rows])

    def training_step(self, batch: Mapping[str, Any], batch_idx: int) -> torch.Tensor | None:
        image, source = batch["image"], batch["stereo"]
        if self.train_batch_per_process is None:  # reported in metrics.json: what one process is fed
            self.train_batch_per_process = int(image.shape[0])
        if not bool(self.calibration.any()):
            focal_over_width = batch["K"][0, 0, 0].float() / image.shape[-1]
            self.calibration.copy_(torch.stack([focal_over_width, batch["baseline"][0].float()]))
            offset = _disparity_offset(batch)
            if torch.is_tensor(offset):
                self.disparity_offset.copy_(offset[0])
            K, (height, width) = batch["K"][0].float(), image.shape[-2:]
            cx = K[0, 2]
            if "mirrored" in batch and bool(batch["mirrored"][0]):
                # A mirrored target is the right camera (a flip-with-swap, or an `r` line): cx -> W - 1 - cx
                # undoes the mirror, less the offset gives the left camera's, which the rest of the batch has.
                cx = (width - 1) - cx - self.disparity_offset * width
            self.intrinsics.copy_(torch.stack([K[0, 0] / width, K[1, 1] / height, cx / width, K[1, 2] / height]))
        loss, terms, disparities = self.objective(batch)
        finite = bool(torch.isfinite(loss))
        trainer = self._trainer
        if trainer is not None and trainer.world_size > 1:
            # Decided by all processes together: a rank that stopped alone would leave the others waiting in the
            # gradient all-reduce. One scalar all-reduce per step.
            finite = trainer.strategy.reduce_boolean_decision(finite, all=True)
        if not finite:
            return self._handle_nonfinite({"loss": loss.detach(), **terms})
        batch_size = image.shape[0]
        self.log_dict({f"train/{k}": v for k, v in terms.items()}, batch_size=batch_size, sync_dist=False)
        self.log("train/loss", loss.detach(), prog_bar=True, batch_size=batch_size)
        if (
            self._trainer is not None
            and self.log_images_every_n_steps
            and self.global_step % self.log_images_every_n_steps == 0
        ):
            self._log_images(image, source, disparities[0])
        return loss

    def _pose_loss(self, batch: Mapping[str, Any], disparity: torch.Tensor) -> tuple[torch.Tensor, dict]:
        image, context, K = batch["image"], batch["context"], batch["K"]
        height, width = image.shape[-2:]
        # The whole pose branch runs in float32, also under a bfloat16-mixed trainer (where only the depth net
        # keeps bfloat16): the depth for the warp, which bfloat16 would round to 8 significant bits (steps of
        # 0.4-0.8 %), and PoseNet with the multi-view loss, whose metric translations and photometric
        # residuals bfloat16 rounds likewise. Measured in the pose-only stage on the 2-core CPU (256x96, batch 8):
        # 0.51-0.65 s per step this way, 0.68 s all in float32, 0.45 s all in bfloat16 (docs/odometry.md).
        with autocast_disabled(image.device):
            disparity = disparity.float()
            if disparity.shape[-2:] != (height, width):
                disparity = F.interpolate(disparity, size=(height, width), mode="bilinear", align_corners=False)
            depth = disparity_to_depth(
                disparity, K[:, 0, 0].float(), batch["baseline"].float(), width,
                disparity_offset=_disparity_offset(batch),
            )  # fmt: skip
            # PoseNet stacks the frames along channels itself, so the memory format of its inputs does not matter.
            poses = self.pose_net(image.float(), context.float())
            return self.multiview_loss(image.float(), context.float(), depth, poses.transforms, K.float())

    def _handle_nonfinite(self, terms: Mapping[str, torch.Tensor]) -> None:
        listing = ", ".join(f"{k}={float(v):.4g}" for k, v in sorted(terms.items()))
        where = "" if not bool(torch.isfinite(terms["loss"])) else " on another process (this one's terms follow)"
        message = (
            f"non-finite training loss{where} at global step {self.global_step} (epoch {self.current_epoch}): {listing}"
        )
        trainer = self._trainer  # None outside a Trainer (the property would raise)
        if self.on_nonfinite == "skip" and (trainer is None or trainer.world_size == 1):
            log.warning("skipping the batch (model.on_nonfinite=skip): %s", message)
            if trainer is not None:
                self.log("train/skipped_nonfinite", 1.0, reduce_fx="sum")
            return None
        raise NonFiniteLossError(
            message + ". The optimiser was not stepped. Lower model.optimizer.lr, check the input data, or set "
            "model.on_nonfinite=skip (single process only) to drop such batches."
        )

    def on_fit_start(self) -> None:
        if self.on_nonfinite == "skip" and self.trainer.world_size > 1:
            raise ValueError("model.on_nonfinite=skip cannot be used with more than one process; use 'raise'")
        if self.compile_requested and not self.compiled:
            # Here, not in __init__: the device is known, and a module built only to load weights compiles nothing.
            self.compiled = compile_modules([self.depth_net, self.stereo_loss], self.device.type)

    # ------------------------------------------------------------------ evaluation
    def update_depth_metrics(self, metric: DepthMetrics, batch: Mapping[str, Any]) -> None:
        """Predict the batch's disparity and score it against its ``gt_depth`` (Eigen protocol order)."""
        disparity = self.predict_disparity(batch["image"]).float()
        train_width = batch["image"].shape[-1]
        # Intrinsics scale with width (fx' = fx W'/W), so the focal length at the GT width follows from the
        # training-resolution K; the protocol resizes the disparity to the GT size, then converts.
        focal_train = batch["K"][:, 0, 0].float()
        baseline = batch["baseline"].float()
        offset = _disparity_offset(batch)
        offsets = offset.tolist() if torch.is_tensor(offset) else [offset] * disparity.shape[0]
        mirrored = batch["mirrored"].tolist() if "mirrored" in batch else [False] * disparity.shape[0]
        for i in range(disparity.shape[0]):
            gt_height, gt_width = (int(v) for v in batch["gt_size"][i])
            gt = batch["gt_depth"][i : i + 1, :, :gt_height, :gt_width]
            depth = disparity_to_depth_at_gt_resolution(
                disparity[i : i + 1],
                (gt_height, gt_width),
                focal_train[i] * gt_width / train_width,
                baseline[i],
                disparity_offset=offsets[i],
            )
            if mirrored[i]:
                # An `r` split line arrives mirrored (its stereo partner on its right, as training wants); the
                # crop is a region of the camera's own image (Garg's is one column asymmetric): score it unmirrored.
                depth, gt = depth.flip(-1), gt.flip(-1)
            metric.update(depth, gt)

    def validation_step(self, batch: Mapping[str, Any], batch_idx: int) -> None:
        if "gt_depth" in batch:
            self.update_depth_metrics(self.val_metrics, batch)
        if "gt_depth" in batch and self.stage != "pose":
            return
        # The pose stage, and any data without depth ground truth (KITTI odometry, the synthetic odometry
        # sequences), is scored by the stage's own self-supervised loss on the held-out frames: `val/loss`,
        # lower is better (the pose stage's model selection: depth metrics say nothing about the pose net).
        loss, _, _ = self.objective(batch)
        self.log("val/loss", loss.detach().float(), batch_size=batch["image"].shape[0], sync_dist=True)

    def on_validation_epoch_end(self) -> None:
        if self.val_metrics.update_count == 0:  # `val/loss` batches only
            return
        values = self.val_metrics.compute()
        self.log_dict({f"val/{k}": float(v) for k, v in values.items()}, sync_dist=False)
        self.val_metrics.reset()

    def test_step(self, batch: Mapping[str, Any], batch_idx: int) -> None:
        self.update_depth_metrics(self.test_metrics, batch)

    def on_test_epoch_end(self) -> None:
        values = self.test_metrics.compute()
        self.log_dict({f"test/{k}": float(v) for k, v in values.items()}, sync_dist=False)
        self.test_metrics.reset()

    # ------------------------------------------------------------------ logging
    def _log_images(self, image: torch.Tensor, source: torch.Tensor, disparity: torch.Tensor) -> None:
        logger = self.logger
        experiment = getattr(logger, "experiment", None)
        if experiment is None or not hasattr(experiment, "add_image") or not self.trainer.is_global_zero:
            return
        with torch.no_grad():
            disparity0 = disparity[:1].detach().float()
            if disparity0.shape[-2:] != image.shape[-2:]:
                disparity0 = F.interpolate(disparity0, size=image.shape[-2:], mode="bilinear", align_corners=False)
            target0, source0 = image[:1].float(), source[:1].float()
            reconstruction = self.stereo_loss.reconstruct(disparity0, source0)
            error = self.stereo_loss.error_map(disparity0, target0, source0)
        panel = viz.stack_panel(
            [
                viz.image_to_uint8(target0[0]),
                viz.colorize(disparity0[0, 0], cmap="magma"),
                viz.image_to_uint8(reconstruction[0]),
                viz.colorize(error[0, 0], cmap="viridis"),
            ]
        )
        experiment.add_image("train/target_disparity_reconstruction_error", viz.panel_to_chw(panel), self.global_step)

    # ------------------------------------------------------------------ optimisation
    def configure_optimizers(self) -> Any:
        params = [p for p in self.parameters() if p.requires_grad]
        optimizer = self.optimizer_factory(params)
        if self.scheduler_factory is None:
            return optimizer
        scheduler = self.scheduler_factory(optimizer)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "epoch", "frequency": 1}}

    @classmethod
    def load_from_checkpoint(  # type: ignore[override]
        cls,
        checkpoint_path: Any,
        map_location: Any = None,
        hparams_file: Any = None,
        strict: bool | None = None,
        **kwargs: Any,
    ) -> SuperDepthModule:
        """The module of a superdepth checkpoint or weights file, in eval mode, what Lightning users type first.

        Lightning's own version rebuilds the module from saved hyper-parameters (unpickled objects); this one
        rebuilds it from the checkpoint's stored config, read as data and checked
        (:func:`superdepth.model_files.load_model`), and loads the weights strictly. ``hparams_file`` and
        keyword overrides are not supported: the stored config is what the weights were trained with.
        """
        if hparams_file is not None or kwargs or strict is False:
            raise TypeError(
                "SuperDepthModule.load_from_checkpoint takes the checkpoint (and map_location) only: the model is "
                "rebuilt from the config stored in the file, and its weights loaded strictly"
            )
        module, _ = load_model(checkpoint_path, map_location=map_location or "cpu")
        return module

    def _load_from_state_dict(self, state_dict: dict[str, Any], prefix: str, *args: Any, **kwargs: Any) -> None:
        # Checkpoints written before the intrinsics were recorded load with them unknown (zeros), as untrained.
        state_dict.setdefault(prefix + "intrinsics", torch.zeros(4))
        # Those written before the disparity offset was recorded load with 0, the offset every depth was then made
        # with (exact for KITTI and the synthetic world, whose views share one K).
        state_dict.setdefault(prefix + "disparity_offset", torch.zeros(()))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint[CONFIG_KEY] = {"config": getattr(self, "run_config", None), "version": __version__}
