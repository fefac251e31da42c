"""Training entry point: ``python -m superdepth.train [overrides]`` (console script ``superdepth-train``).

Seeds, instantiates the DataModule and the SuperDepthModule from ``conf/train.yaml``, fits, tests the best
checkpoint, and writes into the Hydra run dir:

- ``checkpoints/last.ckpt`` and ``checkpoints/best-*.ckpt`` (best by ``val/abs_rel``; by the self-supervised
  ``val/loss`` in the pose stage and where validation has no depth ground truth, e.g. KITTI odometry),
- ``metrics.json``: final test metrics, a constant-depth baseline on the same split, and a config summary,
- ``tensorboard/``: scalars and image panels,
- ``.hydra/``: the composed config, so the run can be reproduced.

``ckpt_path=last`` resumes from ``checkpoints/last.ckpt`` of the run dir (give ``hydra.run.dir=`` of the
run to resume); ``ckpt_path=PATH`` resumes from a file. Resuming restores the global step, the optimiser
and scheduler state, and the position in the epoch's data order.
"""

from __future__ import annotations

import json
import logging
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from superdepth.config import CONF_DIR, check_train_config, config_summary, quiet_known_warnings

__all__ = ["main", "run"]

log = logging.getLogger(__name__)


def run(cfg: DictConfig, run_dir: str | Path | None = None) -> dict[str, Any]:
    """Fit and test one configuration; returns what is written to ``metrics.json``.

    ``run_dir`` defaults to the Hydra run dir; pass it when calling with a config composed outside
    ``@hydra.main`` (tests, notebooks).
    """
    import lightning.pytorch as pl
    from hydra.core.hydra_config import HydraConfig
    from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint, RichProgressBar
    from lightning.pytorch.loggers import TensorBoardLogger

    from superdepth.callbacks import LastCheckpoint
    from superdepth.checkpoint import attach_config, initialise_from_checkpoint
    from superdepth.report import constant_depth_baseline, print_run_summary

    quiet_known_warnings()
    check_train_config(cfg)
    if run_dir is None:
        if not HydraConfig.initialized():
            raise ValueError("run(cfg) outside a Hydra app needs run_dir=, the folder to write the run into")
        run_dir = HydraConfig.get().runtime.output_dir
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt_dir = run_dir / "checkpoints"
    started = time.perf_counter()

    pl.seed_everything(int(cfg.seed), workers=True)
    datamodule = hydra.utils.instantiate(cfg.data)
    module = hydra.utils.instantiate(cfg.model)
    attach_config(module, cfg)
    if cfg.get("init_from"):
        loaded = initialise_from_checkpoint(module, cfg.init_from)
        log.info("init_from=%s: loaded %d weight tensors", cfg.init_from, len(loaded))

    # Model selection: the stereo stage by the depth error where validation has depth ground truth; the pose
    # stage, and data without depth ground truth, by the self-supervised loss on the validation frames.
    has_depth_gt = bool(getattr(datamodule, "has_depth_gt", True))
    select_by_loss = not has_depth_gt or cfg.model.get("stage") == "pose"
    checkpoint = ModelCheckpoint(
        dirpath=ckpt_dir,
        filename="best-{epoch:03d}-{step:06d}",
        monitor="val/loss" if select_by_loss else "val/abs_rel",
        mode="min",
        save_top_k=1,
        auto_insert_metric_name=False,
    )
    # last.ckpt at every validation and at whatever state ends the run (max_steps mid-epoch, max_epochs, a
    # crash, Ctrl-C). Not ModelCheckpoint(save_last=True): it also writes at the end of a max_steps stop,
    # after the loops have counted the cut epoch as done, which would resume at the wrong data position.
    callbacks = [checkpoint, LastCheckpoint(ckpt_dir)]
    if cfg.get("checkpoint_every_n_steps"):
        # Only last.ckpt, every N steps: what a hard kill (SIGKILL, out of memory) can cost is then N steps.
        every = int(cfg.checkpoint_every_n_steps)
        callbacks.append(
            ModelCheckpoint(
                dirpath=ckpt_dir, filename="last", every_n_train_steps=every, save_top_k=1, enable_version_counter=False
            )
        )
    callbacks.append(LearningRateMonitor(logging_interval="epoch"))
    if cfg.progress_bar:
        callbacks.append(RichProgressBar(leave=True))
    logger = TensorBoardLogger(save_dir=str(run_dir), name="tensorboard", version="", default_hp_metric=False)
    trainer = hydra.utils.instantiate(
        cfg.trainer,
        callbacks=callbacks,
        logger=logger,
        default_root_dir=str(run_dir),
        enable_progress_bar=bool(cfg.progress_bar),
    )

    resume_from = _resolve_ckpt_path(cfg.get("ckpt_path"), ckpt_dir)
    with warnings.catch_warnings():
        # Lightning warns that a mid-epoch resume is unreliable unless the DataLoader itself is stateful; the
        # DataModule restores the position in the epoch's order (superdepth.data.sampling), so it is exact.
        warnings.filterwarnings("ignore", message=r".*resuming from a checkpoint that ended before the epoch.*")
        trainer.fit(module, datamodule=datamodule, ckpt_path=resume_from, weights_only=True)

    best = checkpoint.best_model_path or None
    tested_ckpt = best if best and Path(best).is_file() else None
    test_metrics: dict[str, float] = {}
    if has_depth_gt:
        test_results = trainer.test(module, datamodule=datamodule, ckpt_path=tested_ckpt, weights_only=True, verbose=False)
        test_metrics = {k.removeprefix("test/"): float(v) for k, v in (test_results[0] if test_results else {}).items()}
    else:
        log.info("no depth ground truth in data (layout %s): depth test skipped; score the pose net with "
                 "superdepth-eval task=odometry checkpoint=%s", getattr(datamodule, "layout", "?"),
                 tested_ckpt or ckpt_dir / "last.ckpt")

    baseline = None
    if cfg.report_baseline and has_depth_gt and trainer.is_global_zero:
        baseline = constant_depth_baseline(datamodule, cfg.model.metrics)
    result: dict[str, Any] = {
        "test": test_metrics,
        "constant_depth_baseline": baseline,
        "checkpoint": str(tested_ckpt or (ckpt_dir / "last.ckpt")),
        "global_step": int(trainer.global_step),
        "world_size": int(trainer.world_size),
        "wall_time_s": round(time.perf_counter() - started, 1),
        "config": config_summary(cfg),
    }
    if trainer.is_global_zero:
        (run_dir / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
        print_run_summary(result, run_dir)
    return result


def _resolve_ckpt_path(value: Any, ckpt_dir: Path) -> str | None:
    if value in (None, "", "null"):
        return None
    if str(value) == "last":
        last = ckpt_dir / "last.ckpt"
        if not last.is_file():
            raise FileNotFoundError(
                f"ckpt_path=last: no {last}. Pass the run dir of the run to resume as hydra.run.dir=DIR, "
                "or give ckpt_path=PATH to a checkpoint file."
            )
        return str(last)
    path = Path(str(value)).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"ckpt_path={value}: no such checkpoint file")
    return str(path)


@hydra.main(config_path=str(CONF_DIR), config_name="train", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> float | None:
    result = run(cfg)
    # The return value is what Hydra's sweepers optimise: lower abs_rel is better.
    return result["test"].get("abs_rel")


def main() -> None:
    """Console script ``superdepth-train``."""
    _hydra_main()


if __name__ == "__main__":
    main()
    sys.exit(0)
