"""Where the Hydra configs live, and the checks every entry point runs before touching any data."""

from __future__ import annotations

import logging
import math
import os
import warnings
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, ListConfig, OmegaConf

from superdepth.checks import check_size_multiple
from superdepth.errors import ConfigError

__all__ = [
    "CONF_DIR",
    "CONF_DIR_ENV",
    "check_resolution",
    "check_train_config",
    "config_summary",
    "evaluation_data_config",
    "group_choices",
    "quiet_known_warnings",
]


CONF_DIR_ENV = "SUPERDEPTH_CONF_DIR"


def _find_conf_dir() -> Path:
    """``$SUPERDEPTH_CONF_DIR``; else the configs inside the installed package (a wheel maps the source tree's
    ``conf/`` to ``superdepth/conf``); else the source tree's own ``conf/`` (a checkout, or an editable install)."""
    override = os.environ.get(CONF_DIR_ENV)
    if override:
        # Not checked here (this runs at import): Hydra names the folder when it holds no config.
        return Path(override).expanduser().resolve()
    installed = Path(__file__).resolve().parent / "conf"
    if (installed / "train.yaml").is_file():
        return installed
    # src/superdepth/config.py -> the repository root's conf/.
    return Path(__file__).resolve().parents[2] / "conf"


CONF_DIR = _find_conf_dir()


def quiet_known_warnings() -> None:
    """Silence the one known-harmless warning, and print Lightning's messages once.

    Lightning 2.6 warns about torch.utils._pytree.LeafSpec under torch 2.13 on every run; nothing else is
    filtered. Hydra configures the root logger, and Lightning adds its own console handler on top, so each
    message would print twice: Lightning's handler goes, its records still reach Hydra's console and log file.
    """
    # torch's LeafSpec is @deprecated(category=FutureWarning); only that category, only that message.
    warnings.filterwarnings("ignore", message=r".*LeafSpec.*", category=FutureWarning)
    for name in ("lightning", "lightning.pytorch", "lightning.fabric"):
        logger = logging.getLogger(name)
        for handler in list(logger.handlers):
            if type(handler) is logging.StreamHandler:
                logger.removeHandler(handler)
        logger.propagate = True


def check_resolution(width: Any, height: Any, where: str = "resolution") -> tuple[int, int]:
    """Refuse a training resolution DispNet cannot take, naming the nearest valid one."""
    try:
        w, h = int(width), int(height)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: width and height must be integers, got {width!r} x {height!r}") from err
    try:
        check_size_multiple(h, w, where)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return w, h


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_positive_int(value: Any) -> bool:
    return _is_int(value) and value > 0


def _is_positive_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def _check_value(cfg: DictConfig, key: str, is_valid: Any, expected: str) -> None:
    """``ConfigError`` naming ``key`` unless its value (absent keys are not checked) passes ``is_valid``."""
    missing = object()
    value = OmegaConf.select(cfg, key, default=missing)
    if value is not missing and not is_valid(value):
        raise ConfigError(f"{key}={value!r}: must be {expected}")


def per_process_batch_size(batch_size: int, world_size: int) -> int:
    """The training batch of each of ``world_size`` processes: ``batch_size`` (``data.batch_size``, the total)
    divided evenly; ``ConfigError`` naming the keys where it does not divide."""
    if world_size < 1 or batch_size % world_size:
        raise ConfigError(
            f"data.batch_size={batch_size} is the total training batch and must divide evenly over the "
            f"{world_size} processes (trainer.devices x trainer.num_nodes); choose a multiple of {world_size} "
            "or fewer devices"
        )
    return batch_size // world_size


def configured_world_size(cfg: DictConfig) -> int | None:
    """``trainer.devices x trainer.num_nodes`` where the config fixes them (an int or a list of devices); ``None``
    where Lightning decides at start-up (``auto``, ``-1``)."""
    devices = OmegaConf.select(cfg, "trainer.devices", default=1)
    nodes = OmegaConf.select(cfg, "trainer.num_nodes", default=1)
    if isinstance(devices, (list, ListConfig)):
        devices = len(devices)
    if not _is_positive_int(devices) or not _is_positive_int(nodes):
        return None
    return int(devices) * int(nodes)


def check_train_config(cfg: DictConfig) -> None:
    """Checks that must fail before any data is read or rendered."""
    check_resolution(cfg.resolution.width, cfg.resolution.height)
    missing = [k for k in ("model", "data", "trainer") if k not in cfg or cfg[k] is None]
    if missing:
        raise ConfigError(f"config: missing top-level key(s) {missing}; compose conf/train.yaml")
    _check_value(cfg, "seed", _is_int, "an integer")
    _check_value(cfg, "model.optimizer.lr", _is_positive_number, "a positive, finite number")
    _check_value(cfg, "data.batch_size", _is_positive_int, "a positive integer")
    _check_value(cfg, "trainer.max_steps", lambda v: _is_int(v) and (v == -1 or v > 0), "-1 or a positive integer")
    _check_value(
        cfg,
        "trainer.max_epochs",
        lambda v: v is None or (_is_int(v) and (v == -1 or v > 0)),
        "null, -1 or a positive integer",
    )
    _check_value(
        cfg, "checkpoint_every_n_steps", lambda v: v is None or _is_positive_int(v), "null or a positive integer"
    )
    _check_value(cfg, "overwrite", lambda v: v is None or isinstance(v, bool), "true or false")
    _check_value(cfg, "ckpt_path", lambda v: v is None or isinstance(v, str), "null, last or a path")
    _check_value(cfg, "init_from", lambda v: v is None or isinstance(v, str), "null or a path")
    flip_mode = OmegaConf.select(cfg, "data.augment.flip_mode", default="swap")
    frozen = cfg.model.get("stage") == "pose" and bool(cfg.model.get("freeze_depth"))
    if flip_mode == "mirror" and not frozen:
        raise ConfigError(
            "data.augment.flip_mode=mirror leaves the stereo partner on the target's left, which the stereo loss "
            "cannot use: it is only for the pose stage with model.freeze_depth=true; use flip_mode=swap"
        )


def group_choices() -> dict[str, str]:
    """The config-group choices of the current Hydra run (``{}`` outside Hydra)."""
    if not HydraConfig.initialized():
        return {}
    choices = HydraConfig.get().runtime.choices
    return {k: str(v) for k, v in choices.items() if not k.startswith("hydra/") and v is not None}


def config_summary(cfg: DictConfig) -> dict[str, Any]:
    """The few values that identify a run, for ``metrics.json`` and the tables built from it."""
    model = cfg.model
    summary = {
        "choices": group_choices(),
        "experiment": cfg.get("experiment_name"),
        "resolution": f"{cfg.resolution.width}x{cfg.resolution.height}",
        "stage": model.get("stage"),
        "flip_augmentation": bool(model.get("flip_augmentation", False)),
        "seed": int(cfg.seed),
        "lr": OmegaConf.select(cfg, "model.optimizer.lr"),
        "batch_size": OmegaConf.select(cfg, "data.batch_size"),
        "max_epochs": OmegaConf.select(cfg, "trainer.max_epochs"),
        "max_steps": OmegaConf.select(cfg, "trainer.max_steps"),
        "precision": str(OmegaConf.select(cfg, "trainer.precision")),
        "devices": OmegaConf.select(cfg, "trainer.devices"),
    }
    return summary


def evaluation_data_config(cfg: DictConfig, run_cfg: DictConfig | None) -> DictConfig:
    """The data config an evaluation (``conf/eval.yaml``, any task) reads.

    The ``data=`` choice of the evaluation command when it has one, else the checkpoint's own (``run_cfg``),
    resolved; at the checkpoint's training resolution where there is a checkpoint, with the evaluation's
    ``batch_size`` and ``num_workers``.
    """
    if cfg.get("data") is not None:
        # Unresolved (its height / width fall back where the evaluation has no resolution group), so it stays a
        # child of a root that still holds `paths`, which its ${paths.*} interpolations read.
        root = OmegaConf.create({"paths": OmegaConf.to_container(cfg.paths, resolve=True) if "paths" in cfg else {}})
        root.data = OmegaConf.to_container(cfg.data, resolve=False)
        data = root.data
    elif run_cfg is not None:
        if OmegaConf.select(run_cfg, "data._target_") is None:
            raise ConfigError(
                "evaluate: the model file carries no data config (a weights file keeps none): give a data=<group> "
                "choice, e.g. data=kitti_eigen data.root=... or data=synthetic"
            )
        data = OmegaConf.create(OmegaConf.to_container(run_cfg.data, resolve=True))
    else:
        raise ConfigError("evaluate: give checkpoint=PATH (its data config is used) or a data=<group> choice")
    if run_cfg is not None:
        data.height, data.width = int(run_cfg.resolution.height), int(run_cfg.resolution.width)
    data.eval_batch_size = int(cfg.batch_size)
    data.num_workers = int(cfg.num_workers)
    return data
