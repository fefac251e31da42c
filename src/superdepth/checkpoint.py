"""Checkpoints are data: loading never runs code, and a checkpoint's saved config rebuilds its model.

Every checkpoint written by ``superdepth.train`` carries, next to Lightning's own entries, a
``"superdepth"`` entry with the resolved run configuration as plain containers. ``load_checkpoint``
reads with ``torch.load(..., weights_only=True)``, which refuses any pickle that would construct
arbitrary objects (and so could run code). The saved config is data too: ``saved_config`` refuses any
``_target_`` outside superdepth's allowlist (``superdepth.trusted_targets``) and any interpolation before
anything is built, and every reader of a checkpoint (``load_module``: predict, evaluate, export;
``initialise_from_checkpoint``: ``init_from=``; ``check_resume_checkpoint``: ``ckpt_path=``) goes through it.
``load_module`` then rebuilds the model from the saved config and loads the weights strictly.
"""

from __future__ import annotations

import pickle
import re
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from superdepth.errors import SuperDepthError, one_line
from superdepth.trusted_targets import MODEL_TARGETS, check_trusted_config

__all__ = [
    "CONFIG_KEY",
    "CheckpointError",
    "CorruptCheckpointError",
    "attach_config",
    "build_module",
    "initialise_from_checkpoint",
    "load_checkpoint",
    "load_module",
    "resolve_device",
    "saved_config",
]

CONFIG_KEY = "superdepth"


class CheckpointError(SuperDepthError, RuntimeError):
    """A checkpoint file is missing, unsafe, or not a superdepth checkpoint."""


class CorruptCheckpointError(CheckpointError):
    """A checkpoint file cannot be read as one: truncated, damaged, or not a checkpoint at all."""


def attach_config(module: Any, cfg: DictConfig) -> None:
    """Give ``module`` the resolved run config, which its ``on_save_checkpoint`` stores in every checkpoint."""
    module.run_config = OmegaConf.to_container(cfg, resolve=True)


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint as data only (``weights_only=True``); refuse anything else with a clear error."""
    path = Path(path).expanduser()
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file")
    try:
        checkpoint = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as err:
        # torch reports a forbidden object as "Unsupported global: GLOBAL module.name"; other unpickling errors
        # (e.g. "invalid load key") are damaged files. Its advice to load with weights_only=False is left out.
        named = re.search(r"GLOBAL (\S+)", str(err))
        if named is None:
            detail = next(
                (line.strip() for line in str(err).splitlines() if "Unsupported" in line), "unpickling failed"
            )
            raise CorruptCheckpointError(
                f"checkpoint {path}: unreadable, truncated or not a checkpoint ({detail})"
            ) from None
        raise CheckpointError(
            f"checkpoint {path}: refused. It contains objects that are not plain tensors and containers (it names "
            f"{named.group(1)}), so loading it could run code; superdepth only loads data checkpoints"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as err:
        first_line = str(err).splitlines()[0].split(". ")[0] if str(err) else type(err).__name__
        raise CorruptCheckpointError(
            f"checkpoint {path}: unreadable, truncated or not a checkpoint ({first_line})"
        ) from None
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint:
        raise CorruptCheckpointError(f"checkpoint {path}: not a Lightning checkpoint (no 'state_dict' entry)")
    return checkpoint


def saved_config(checkpoint: dict[str, Any], path: str | Path = "<checkpoint>") -> DictConfig:
    """The run configuration stored in a superdepth checkpoint, checked to be data before it is returned:
    every ``_target_`` in it must be trusted (``superdepth.trusted_targets``), else ``CheckpointError`` naming
    the key path; nothing in it is imported or called here."""
    entry = checkpoint.get(CONFIG_KEY)
    if not isinstance(entry, dict) or not isinstance(entry.get("config"), dict):
        raise CheckpointError(
            f"checkpoint {path}: no '{CONFIG_KEY}' entry with the run config; it was not written by superdepth.train"
        )
    config = entry["config"]
    if not isinstance(config.get("model"), dict) or not isinstance(config.get("resolution"), dict):
        raise CheckpointError(f"checkpoint {path}: its stored config has no model and resolution")
    check_trusted_config(config, f"checkpoint {path}", error=CheckpointError)
    return OmegaConf.create(config)


def resolve_device(name: str | None) -> torch.device:
    """The ``device=`` of the entry points: ``name``, or cuda when available, else cpu."""
    return torch.device(name or ("cuda" if torch.cuda.is_available() else "cpu"))


def load_module(path: str | Path, map_location: str | torch.device = "cpu") -> tuple[Any, DictConfig]:
    """Rebuild the ``SuperDepthModule`` of a checkpoint from its saved config and load its weights.

    Returns ``(module in eval mode on map_location, run config)``.
    """
    checkpoint = load_checkpoint(path, map_location=map_location)
    cfg = saved_config(checkpoint, path)
    module = build_module(cfg, checkpoint["state_dict"], f"checkpoint {path}")
    # load_state_dict copies into the module's own (CPU) tensors, so the module itself must move.
    module.to(map_location)
    module.eval()
    return module, cfg


def build_module(cfg: DictConfig, state_dict: dict[str, torch.Tensor], source: str) -> Any:
    """The ``SuperDepthModule`` that the checked config ``cfg`` builds, with ``state_dict`` loaded: every name
    and shape must match (``CheckpointError`` naming ``source`` otherwise)."""
    # Only the model node is built: it may name only what a model holds (no Trainer, logger or data module).
    check_trusted_config(cfg.model, source, error=CheckpointError, base=MODEL_TARGETS, prefix="model")
    try:
        module = hydra.utils.instantiate(cfg.model)
    except Exception as error:  # any failure of a checked config to build is the file's
        # Hydra's message spans lines (the target, the cause, the key): one line, as every refusal of a file.
        raise CheckpointError(
            f"{source}: its stored model config does not build with this superdepth (a checkpoint of another "
            f"version?): {one_line(error)}"
        ) from error
    own = module.state_dict()
    mismatched = [k for k, v in state_dict.items() if k in own and tuple(own[k].shape) != tuple(v.shape)]
    if mismatched:
        name = mismatched[0]
        raise CheckpointError(
            f"{source}: weights do not match the model its config builds ({len(mismatched)} tensors of other "
            f"shapes, e.g. {name} {tuple(state_dict[name].shape)} vs {tuple(own[name].shape)})"
        )
    missing, unexpected = module.load_state_dict(state_dict, strict=False)
    if missing or unexpected:
        raise CheckpointError(
            f"{source}: weights do not match the model its config builds "
            f"(missing {list(missing)[:5]}, unexpected {list(unexpected)[:5]})"
        )
    module.run_config = OmegaConf.to_container(cfg, resolve=True)
    return module


def initialise_from_checkpoint(
    module: torch.nn.Module, path: str | Path, required_prefix: str = "depth_net."
) -> list[str]:
    """Start a new stage from another run's weights (``init_from=``): not a resume, the optimiser starts fresh.

    Every parameter of ``module`` that the checkpoint holds with the same shape is loaded; all of those under
    ``required_prefix`` (the depth net) must be there, others (a pose net new in this stage) may be missing.
    Returns the names of the loaded entries.
    """
    checkpoint = load_checkpoint(path)
    # Only the weights are used, but a checkpoint that carries code in its config is refused all the same.
    saved_config(checkpoint, path)
    saved = checkpoint["state_dict"]
    own = module.state_dict()
    required = [k for k in own if k.startswith(required_prefix)]
    missing = [k for k in required if k not in saved]
    mismatched = [k for k in own if k in saved and tuple(saved[k].shape) != tuple(own[k].shape)]
    if missing or mismatched:
        detail = [f"{len(missing)} missing (e.g. {missing[:3]})"] if missing else []
        detail += [f"{len(mismatched)} with other shapes (e.g. {mismatched[:3]})"] if mismatched else []
        raise CheckpointError(
            f"init_from={path}: its weights do not fit this model's {required_prefix.rstrip('.')}: "
            + "; ".join(detail)
            + ". Was it trained with another upsampler or width_multiplier?"
        )
    loaded = [k for k in own if k in saved]
    module.load_state_dict({k: saved[k] for k in loaded}, strict=False)
    return loaded
