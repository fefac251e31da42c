"""Training entry point: ``python -m superdepth.train [overrides]`` (console script ``superdepth-train``).

Seeds, instantiates the DataModule and the SuperDepthModule from ``conf/train.yaml``, fits, tests the best
checkpoint, and writes into the Hydra run dir:

- ``checkpoints/last.ckpt`` and ``checkpoints/best-*.ckpt`` (best by ``val/abs_rel``; by the self-supervised
  ``val/loss`` in the pose stage and where validation has no depth ground truth, e.g. KITTI odometry),
- ``metrics.json``: final test metrics, a constant-depth baseline on the same split, and a config summary,
- ``tensorboard/``: scalars, image panels and the run's hparams (the ``logger`` group: ``csv``, ``wandb``,
  ``mlflow``, none (``~logger``), or a list of them; ``conf/logger``),
- ``.hydra/``: the composed config, so the run can be reproduced.

``ckpt_path=last`` resumes from ``checkpoints/last.ckpt`` of the run dir (give ``hydra.run.dir=`` of the
run to resume; ``last-previous.ckpt`` if ``last.ckpt`` is damaged); ``ckpt_path=PATH`` resumes from a file.
Resuming restores the global step, the optimiser and scheduler state, and the position in the epoch's data
order. The run holds its folder (``superdepth.run_folder``): a second run there is refused, and a new run into a
folder that holds one needs ``overwrite=true``; a requeued SLURM job resumes its folder by itself
(``run_folder.requeued_resume``). Checkpoints are written atomically
(``superdepth.checkpoint_io``); SIGTERM writes ``last.ckpt`` and exits 143. See docs/trust_and_durability.md.
The callbacks besides ``LastCheckpoint`` are the ``callbacks`` group (``conf/callbacks``).
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import logging
import re
import runpy
import signal
import time
import warnings
from pathlib import Path
from typing import Any

import hydra
import lightning.pytorch as pl
from hydra.core.hydra_config import HydraConfig
from hydra.errors import InstantiationException
from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.loggers import Logger, TensorBoardLogger
from lightning.pytorch.utilities.exceptions import SIGTERMException
from omegaconf import DictConfig, OmegaConf

from superdepth.callbacks import LastCheckpoint, RunClock
from superdepth.checkpoint import (
    CheckpointError,
    CorruptCheckpointError,
    attach_config,
    initialise_from_checkpoint,
    load_checkpoint,
    saved_config,
)
from superdepth.checkpoint_io import (
    AtomicCheckpointIO,
    choose_resume_checkpoint,
    remove_stale_partials,
    write_atomic,
)
from superdepth.config import check_train_config, config_summary, quiet_known_warnings
from superdepth.errors import ConfigError, SuperDepthError
from superdepth.host import host_summary
from superdepth.host_malloc import tune_from_config
from superdepth.precision import resolve_trainer_precision
from superdepth.provenance import code_identity, utc_timestamp
from superdepth.report import constant_depth_baseline, print_run_summary
from superdepth.run_folder import check_fresh_run_folder, hold_run_folder, is_global_rank_zero, requeued_resume

__all__ = ["run"]

log = logging.getLogger(__name__)


# The loggers whose package superdepth does not install, and the extra of superdepth that does.
OPTIONAL_LOGGER_PACKAGES = {
    "lightning.pytorch.loggers.WandbLogger": "wandb",
    "lightning.pytorch.loggers.MLFlowLogger": "mlflow",
}


class _DropLightningAdverts(logging.Filter):
    """Lightning 2.6 advertises its cloud services at every start: the litlogger tip whenever no ``LitLogger``
    is in use (``LoggerConnector.configure_logger``), the litmodels one when it adds a ModelCheckpoint itself.
    Both come through ``rank_zero_info`` as "💡 Tip: ..."; every other message of that logger passes."""

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        return not (message.startswith("💡 Tip:") and ("litlogger" in message or "litmodels" in message))


def _quiet_lightning_adverts() -> None:
    # rank_zero_info logs through whichever of these its module last named (each package sets its own).
    for name in ("lightning.pytorch.utilities.rank_zero", "lightning.fabric.utilities.rank_zero"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, _DropLightningAdverts) for f in logger.filters):
            logger.addFilter(_DropLightningAdverts())


def run(cfg: DictConfig, run_dir: str | Path | None = None) -> dict[str, Any]:
    """Fit and test one configuration; returns what is written to ``metrics.json``.

    ``run_dir`` defaults to the Hydra run dir; pass it when calling with a config composed outside
    ``@hydra.main`` (tests, notebooks).
    """
    quiet_known_warnings()
    _quiet_lightning_adverts()
    check_train_config(cfg)
    _check_loggers_and_callbacks(cfg)
    # Before the config is stored anywhere (hparams, checkpoints, metrics.json): they name the precision used.
    resolve_trainer_precision(cfg)
    tune_from_config(cfg.get("host_malloc"))  # before the big allocations; null keeps glibc's defaults
    if run_dir is None:
        if not HydraConfig.initialized():
            raise ValueError("run(cfg) outside a Hydra app needs run_dir=, the folder to write the run into")
        run_dir = HydraConfig.get().runtime.output_dir
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise ConfigError(f"hydra.run.dir={run_dir}: is a file, not a folder")
    run_dir.mkdir(parents=True, exist_ok=True)
    # A job that SLURM requeued runs its command line again: it resumes its own folder (also over overwrite=true).
    ckpt_path = requeued_resume(run_dir, cfg.get("ckpt_path")) or cfg.get("ckpt_path")
    with contextlib.ExitStack() as stack:
        if is_global_rank_zero():
            # The other DDP ranks are started by this one (or beside it by SLURM) and write under its lock.
            stack.enter_context(hold_run_folder(run_dir))
            remove_stale_partials(run_dir / "checkpoints")
            if ckpt_path in (None, ""):
                check_fresh_run_folder(run_dir, overwrite=bool(cfg.get("overwrite")))
        return _fit_and_test(cfg, run_dir, ckpt_path)


def _fit_and_test(cfg: DictConfig, run_dir: Path, ckpt_path: Any) -> dict[str, Any]:
    ckpt_dir = run_dir / "checkpoints"
    started = time.perf_counter()
    # Before any data is read: a checkpoint to resume or start from must be whole and trusted.
    resume_from = _resolve_ckpt_path(ckpt_path, ckpt_dir)
    if cfg.get("init_from"):
        _checked_checkpoint_file("init_from", cfg.init_from)

    pl.seed_everything(int(cfg.seed), workers=True)
    datamodule = _instantiate(cfg.data, "data")
    module = _instantiate(cfg.model, "model")
    attach_config(module, cfg)
    if cfg.get("init_from"):
        loaded = initialise_from_checkpoint(module, cfg.init_from)
        log.info("init_from=%s: loaded %d weight tensors", cfg.init_from, len(loaded))

    # Model selection: the stereo stage by the depth error where validation has depth ground truth; the pose
    # stage, and data without depth ground truth, by the self-supervised loss on the validation frames.
    has_depth_gt = bool(getattr(datamodule, "has_depth_gt", True))
    select_by_loss = not has_depth_gt or cfg.model.get("stage") == "pose"
    monitor = "val/loss" if select_by_loss else "val/abs_rel"
    loggers = _build_loggers(cfg, run_dir)
    callbacks, checkpoint = _build_callbacks(cfg, ckpt_dir, monitor, with_loggers=bool(loggers))
    clock = RunClock(started)  # the run's time through resumes: kept in its checkpoints
    callbacks.append(clock)
    hparams = _hyperparameters(cfg)
    for logger in loggers:
        logger.log_hyperparams(hparams)
    trainer = hydra.utils.instantiate(
        cfg.trainer,
        callbacks=callbacks,
        logger=loggers or False,
        default_root_dir=str(run_dir),
        enable_progress_bar=bool(cfg.progress_bar),
        # Checkpoints written beside themselves and renamed into place: whole whatever kills the run.
        plugins=[AtomicCheckpointIO()],
    )
    if hasattr(datamodule, "per_process_batch_size"):
        datamodule.per_process_batch_size(trainer.world_size)  # the total batch must divide: checked before fit

    with warnings.catch_warnings():
        # Lightning warns that a mid-epoch resume is unreliable unless the DataLoader itself is stateful; the
        # DataModule restores the position in the epoch's order (superdepth.data.sampling), so it is exact.
        warnings.filterwarnings("ignore", message=r".*resuming from a checkpoint that ended before the epoch.*")
        try:
            trainer.fit(module, datamodule=datamodule, ckpt_path=resume_from, weights_only=True)
        except SIGTERMException:
            # SIGTERM (what SLURM and most schedulers send before pre-emption): Lightning stops after the running
            # batch and LastCheckpoint has written last.ckpt. Exit non-zero, as a killed process does, so that
            # nothing downstream takes the run for finished (Lightning's own exception exits 0).
            log.error(
                "SIGTERM at step %d: stopped; %s holds the run, resume it with ckpt_path=last hydra.run.dir=%s",
                trainer.global_step,
                ckpt_dir / "last.ckpt",
                run_dir,
            )
            raise SystemExit(128 + signal.SIGTERM) from None

    best = checkpoint.best_model_path or None
    tested_ckpt = best if best and Path(best).is_file() else None
    if best and tested_ckpt is None:
        # A run folder moved or pruned by hand, or a last.ckpt written before 2026-12-22 (it named the best file
        # before the one its validation had just made, and ModelCheckpoint had deleted it).
        log.warning(
            "the best checkpoint %s is missing: testing the last weights instead (metrics.json names last.ckpt); "
            "the best-*.ckpt files in %s are %s",
            best,
            ckpt_dir,
            sorted(p.name for p in ckpt_dir.glob("best-*.ckpt")) or "none",
        )
    test_metrics: dict[str, float] = {}
    if has_depth_gt:
        test_results = trainer.test(
            module, datamodule=datamodule, ckpt_path=tested_ckpt, weights_only=True, verbose=False
        )
        test_metrics = {k.removeprefix("test/"): float(v) for k, v in (test_results[0] if test_results else {}).items()}
    else:
        log.info(
            "no depth ground truth in data (layout %s): depth test skipped; score the pose net with "
            "superdepth-eval task=odometry checkpoint=%s",
            getattr(datamodule, "layout", "?"),
            tested_ckpt or ckpt_dir / "last.ckpt",
        )

    _log_scores(loggers, hparams, test_metrics, checkpoint, trainer.global_step)

    baseline = None
    if cfg.report_baseline and has_depth_gt and trainer.is_global_zero:
        baseline = constant_depth_baseline(datamodule, cfg.model.metrics)
    result: dict[str, Any] = {
        "test": test_metrics,
        "constant_depth_baseline": baseline,
        "checkpoint": str(tested_ckpt or (ckpt_dir / "last.ckpt")),
        "global_step": int(trainer.global_step),
        "world_size": int(trainer.world_size),
        # What the training loop was fed: data.batch_size is the total over all processes.
        "train_batch": {
            "total": int(cfg.data.batch_size),
            "per_process": getattr(module, "train_batch_per_process", None),
            "processes": int(trainer.world_size),
        },
        # Every invocation that trained this run (up to the checkpoint each resume started from), and how much of
        # it came before this one's resume (0 for a run trained in one go).
        "wall_time_s": round(clock.elapsed_s(), 1),
        "wall_time_before_resume_s": round(clock.carried_s, 1),
        "host": host_summary(),
        # The code and the time that made these numbers: a run folder is reused on its overrides alone.
        "code": code_identity(),
        "finished_at": utc_timestamp(),
        "config": config_summary(cfg),
    }
    if trainer.is_global_zero:
        # Atomic: a table driver takes a run with a metrics.json for finished, so a kill mid-write must leave none.
        text = json.dumps(result, indent=2) + "\n"
        write_atomic(run_dir / "metrics.json", lambda file: file.write(text.encode()))
        print_run_summary(result, run_dir)
    return result


def _logger_nodes(cfg: DictConfig) -> dict[str, DictConfig]:
    """The ``logger`` group's loggers by name (none with ``~logger``)."""
    nodes = cfg.get("logger")
    if nodes is None:
        return {}
    return {str(name): node for name, node in nodes.items() if node is not None}


def _check_loggers_and_callbacks(cfg: DictConfig) -> None:
    """Before the run folder is touched or any data read: the chosen loggers can be built, the best checkpoint
    is kept."""
    if cfg.get("logger") is not None and not OmegaConf.is_dict(cfg.logger):
        raise ConfigError(f"logger={cfg.logger}: choose loggers of conf/logger (logger=csv, logger=[tensorboard,csv])")
    for name, node in _logger_nodes(cfg).items():
        if not OmegaConf.is_dict(node) or "_target_" not in node:
            raise ConfigError(f"logger.{name}: needs a _target_, the logger class (see conf/logger)")
        package = OPTIONAL_LOGGER_PACKAGES.get(node._target_)
        if package is not None and importlib.util.find_spec(package) is None:
            raise ConfigError(f"logger={name} needs the {package} package: pip install 'superdepth[{package}]'")
    if OmegaConf.select(cfg, "callbacks.model_checkpoint") is None:
        raise ConfigError(
            "callbacks.model_checkpoint=null: the best checkpoint is what the test scores; keep it "
            "(callbacks.model_checkpoint.save_top_k=N chooses how many are kept)"
        )


def _build_loggers(cfg: DictConfig, run_dir: Path) -> list[Logger]:
    # save_dir is relative to the run dir, which run() knows and the config may not (run(cfg, run_dir=...)
    # outside Hydra): tensorboard/ and csv/ always sit beside checkpoints/.
    return [
        hydra.utils.instantiate(node, save_dir=str(run_dir / str(node.get("save_dir") or ".")))
        for node in _logger_nodes(cfg).values()
    ]


def _instantiate(node: DictConfig, key: str) -> Any:
    """``hydra.utils.instantiate(node)``, where a class refuses a value (its ``ValueError`` / ``TypeError``, e.g.
    ``model.depth_net.max_disparity=-1``, an unknown keyword) as one ``ConfigError`` naming the config node and
    the class, instead of Hydra's message over several lines with the traceback."""
    try:
        return hydra.utils.instantiate(node)
    except InstantiationException as error:
        cause = error.__cause__
        if isinstance(cause, SuperDepthError):
            raise cause from None
        if not isinstance(cause, (ValueError, TypeError)):
            raise
        target = re.search(r"target '([^']+)'", str(error))
        where = f"{key} ({target.group(1)})" if target else key
        raise ConfigError(f"{where}: {cause}") from None


def _build_callbacks(
    cfg: DictConfig, ckpt_dir: Path, monitor: str, with_loggers: bool
) -> tuple[list[pl.Callback], ModelCheckpoint]:
    """The ``callbacks`` group's callbacks, ``monitor: auto`` replaced by the model-selection metric, and
    LastCheckpoint; and the ModelCheckpoint among them, whose best checkpoint is tested."""
    callbacks: list[pl.Callback] = []
    checkpoint = None
    for name, node in (cfg.get("callbacks") or {}).items():
        if node is None:
            continue
        overrides: dict[str, Any] = {}
        if node.get("monitor") == "auto":
            overrides["monitor"] = monitor
        if name == "model_checkpoint":
            overrides["dirpath"] = str(ckpt_dir)
        callback = hydra.utils.instantiate(node, **overrides)
        if name == "model_checkpoint":
            if not isinstance(callback, ModelCheckpoint):
                raise ConfigError(f"callbacks.model_checkpoint._target_={node._target_}: must be a ModelCheckpoint")
            checkpoint = callback
        # Lightning refuses a progress bar with enable_progress_bar=False, and a learning-rate monitor without
        # a logger (logger=null).
        if not cfg.progress_bar and isinstance(callback, pl.callbacks.ProgressBar):
            continue
        if not with_loggers and isinstance(callback, LearningRateMonitor):
            continue
        callbacks.append(callback)
    # last.ckpt at every validation and at whatever state ends the run (max_steps mid-epoch, max_epochs, a
    # crash, Ctrl-C, SIGTERM), and every checkpoint_every_n_steps steps where set: what a hard kill (SIGKILL,
    # out of memory) can cost is then that many steps. Not ModelCheckpoint(save_last=True): it also writes at
    # the end of a max_steps stop, after the loops have counted the cut epoch as done, which would resume at
    # the wrong data position.
    every = int(cfg.checkpoint_every_n_steps) if cfg.get("checkpoint_every_n_steps") else None
    callbacks.append(LastCheckpoint(ckpt_dir, every_n_train_steps=every))
    assert checkpoint is not None, "_check_loggers_and_callbacks requires callbacks.model_checkpoint"
    return callbacks, checkpoint


def _hyperparameters(cfg: DictConfig) -> dict[str, Any]:
    """What tells the runs of a multirun apart: the group choices (``choices/upsampler``, ...) and the key
    hyper-parameters, as ``metrics.json`` summarises them."""
    hparams = config_summary(cfg)
    if hparams["choices"] and "logger" not in hparams["choices"]:
        # Hydra records no choice for a group given as a list (logger=[tensorboard,csv]).
        hparams["choices"]["logger"] = ",".join(_logger_nodes(cfg))
    hparams["flip_probability"] = OmegaConf.select(cfg, "data.augment.flip_probability")
    return hparams


def _log_scores(
    loggers: list[Logger], hparams: dict[str, Any], test: dict[str, float], checkpoint: ModelCheckpoint, step: int
) -> None:
    """The run's scores beside its hparams (``hp/``): what TensorBoard's HParams view compares runs by."""
    scores: dict[str, float] = {}
    if "abs_rel" in test:
        scores["hp/test_abs_rel"] = float(test["abs_rel"])
    if checkpoint.best_model_score is not None and checkpoint.monitor:
        scores["hp/best_" + checkpoint.monitor.replace("/", "_")] = float(checkpoint.best_model_score)
    if not scores:
        return
    for logger in loggers:
        if isinstance(logger, TensorBoardLogger):
            # Writes the hparams summary the HParams view reads, with these scores as its metrics.
            logger.log_hyperparams(hparams, metrics=scores, step=step)
            # The test closed the event file; this writes a second one, flushed now, not whenever the process ends.
            logger.finalize("success")
        else:
            logger.log_metrics(scores, step=step)
            logger.save()


def _checkpoint_problem(path: Path) -> str | None:
    """None for a whole checkpoint written by superdepth.train; why not, for a truncated or unreadable one.
    A checkpoint that would run code (a pickle payload, an untrusted ``_target_``) raises CheckpointError."""
    try:
        checkpoint = load_checkpoint(path)
    except CorruptCheckpointError as error:
        return str(error).removeprefix(f"checkpoint {path}: ")
    saved_config(checkpoint, path)
    return None


def _resolve_ckpt_path(value: Any, ckpt_dir: Path) -> str | None:
    """The file ``ckpt_path=`` resumes from, checked to be whole and trusted before any data is read.

    ``last``: ``checkpoints/last.ckpt`` of the run dir, or the checkpoint written before it
    (``last-previous.ckpt``) where that one is missing or damaged, with a warning naming both.
    """
    if value in (None, "", "null"):
        return None
    if str(value) == "last":
        try:
            path, note = choose_resume_checkpoint(ckpt_dir, _checkpoint_problem)
        except FileNotFoundError:
            raise CheckpointError(
                f"ckpt_path=last: no {ckpt_dir / 'last.ckpt'}. Pass the run dir of the run to resume as "
                "hydra.run.dir=DIR, or give ckpt_path=PATH to a checkpoint file."
            ) from None
        except ValueError as error:
            raise CheckpointError(f"ckpt_path=last: no whole checkpoint to resume from ({error})") from None
        if note:
            log.warning("ckpt_path=last: %s", note)
        return str(path)
    return _checked_checkpoint_file("ckpt_path", value)


def _checked_checkpoint_file(key: str, value: Any) -> str:
    """The path of ``key=value``, a whole and trusted checkpoint file; else CheckpointError naming the key."""
    path = Path(str(value)).expanduser()
    if not path.is_file():
        raise CheckpointError(f"{key}={value}: no such checkpoint file")
    try:
        problem = _checkpoint_problem(path)
    except CheckpointError as error:
        raise CheckpointError(f"{key}={value}: {error}") from None
    if problem:
        raise CheckpointError(f"{key}={value}: {problem}")
    return str(path)


if __name__ == "__main__":
    # `python -m superdepth.train` stays the documented alias of the console script, whose command line lives in
    # superdepth.cli.train (run by name: that module imports this one).
    runpy.run_module("superdepth.cli.train", run_name="__main__", alter_sys=True)
