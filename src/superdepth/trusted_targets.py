"""A config read from disk is data: every class it names must be one that superdepth builds.

A checkpoint stores its run config, and the entry points that rebuild the model from it (predict, evaluate,
export) call ``hydra.utils.instantiate``, which imports and calls whatever a ``_target_`` names, with
whatever ``_args_`` and keyword values the file holds. ``torch.load(weights_only=True)`` makes the pickle
safe, not the config inside it: a ``_target_`` of e.g. ``webbrowser.GenericBrowser.open`` or
``shutil.copyfile`` nested anywhere would run on load. So before anything is instantiated,
``check_trusted_config`` walks the whole stored config and refuses

- a ``_target_`` that is not in ``TRUSTED_TARGETS`` (the project's own models, losses, up-samplers and data
  module, and the torch optimisers / schedulers and Lightning Trainer that its configs may name), wherever it
  sits: nested in a value, in a list, in ``_args_``, with or without ``_partial_``; the ``model`` node a loader
  builds is checked again against ``MODEL_TARGETS`` (no Trainer, logger, callback or data module inside a model);
- any ``${...}`` interpolation, in a key or a value: stored configs are saved resolved, and a resolver such as
  ``oc.decode`` or ``oc.env`` would create nodes or read the environment only after the check;

naming the key path of the first offence. Classes of your own (configs brought with ``hydra.searchpath``) are
trusted by naming them in the environment variable ``SUPERDEPTH_TRUSTED_TARGETS`` (comma-separated dotted
names), which only the user running the command can set.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

from omegaconf import Container, OmegaConf

from superdepth.errors import SuperDepthError

__all__ = [
    "MODEL_TARGETS",
    "TRUSTED_TARGETS",
    "TRUSTED_TARGETS_ENV",
    "UntrustedConfigError",
    "check_trusted_config",
    "trusted_targets",
]

TRUSTED_TARGETS_ENV = "SUPERDEPTH_TRUSTED_TARGETS"

# What a model is built from: loading a checkpoint builds only its config's `model` node, against this list.
MODEL_TARGETS = frozenset(
    {
        # The project's own classes that conf/ instantiates into a model.
        "superdepth.system.SuperDepthModule",
        "superdepth.networks.dispnet.DispNet",
        "superdepth.networks.posenet.PoseNet",
        "superdepth.networks.upsamplers.Bilinear",
        "superdepth.networks.upsamplers.Deconv",
        "superdepth.networks.upsamplers.ResizeConv",
        "superdepth.networks.upsamplers.SubPixel",
        "superdepth.losses.objectives.StereoLoss",
        "superdepth.losses.objectives.MultiViewLoss",
        # Optimisers and schedulers a user may choose on the command line (model.optimizer._target_=...): classes
        # that only take numbers and the parameters / optimiser they are given, nothing that takes a callable.
        "torch.optim.Adam",
        "torch.optim.AdamW",
        "torch.optim.SGD",
        "torch.optim.RMSprop",
        "torch.optim.lr_scheduler.StepLR",
        "torch.optim.lr_scheduler.MultiStepLR",
        "torch.optim.lr_scheduler.ExponentialLR",
        "torch.optim.lr_scheduler.CosineAnnealingLR",
        "torch.optim.lr_scheduler.CosineAnnealingWarmRestarts",
        "torch.optim.lr_scheduler.OneCycleLR",
        "torch.optim.lr_scheduler.LinearLR",
        "torch.optim.lr_scheduler.ConstantLR",
        "torch.optim.lr_scheduler.PolynomialLR",
    }
)

# What a run config names besides its model: the data module, the Trainer, and the loggers and callbacks of
# conf/logger and conf/callbacks (they take paths, names and numbers). Every checkpoint's run config names them,
# though nothing that reads a checkpoint builds them, and they are refused inside its `model` node.
_RUN_ONLY_TARGETS = frozenset(
    {
        "superdepth.data.datamodule.KittiDataModule",
        "lightning.pytorch.Trainer",
        "lightning.pytorch.loggers.TensorBoardLogger",
        "lightning.pytorch.loggers.CSVLogger",
        "lightning.pytorch.loggers.WandbLogger",
        "lightning.pytorch.loggers.MLFlowLogger",
        "lightning.pytorch.callbacks.ModelCheckpoint",
        "lightning.pytorch.callbacks.LearningRateMonitor",
        "lightning.pytorch.callbacks.EarlyStopping",
        "superdepth.callbacks.StepProgressBar",
    }
)

TRUSTED_TARGETS = MODEL_TARGETS | _RUN_ONLY_TARGETS

_HYDRA_FLAGS = ("_partial_", "_recursive_", "_convert_")


class UntrustedConfigError(SuperDepthError, ValueError):
    """A config read from a file names a class superdepth does not build, or holds an interpolation."""


def trusted_targets(base: frozenset[str] = TRUSTED_TARGETS) -> frozenset[str]:
    """``base`` (``TRUSTED_TARGETS``, or ``MODEL_TARGETS`` for a model) plus the dotted names in
    ``$SUPERDEPTH_TRUSTED_TARGETS``."""
    extra = {name.strip() for name in os.environ.get(TRUSTED_TARGETS_ENV, "").split(",") if name.strip()}
    return base | extra


def _key_path(parent: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else str(key)


def check_trusted_config(
    config: Any,
    source: str,
    error: type[Exception] = UntrustedConfigError,
    base: frozenset[str] = TRUSTED_TARGETS,
    prefix: str = "",
) -> None:
    """Raise ``error`` naming ``source`` and the key path unless every ``_target_`` in ``config`` is trusted.

    ``config``: the plain containers (dicts, lists, scalars) as read from the file, before
    ``OmegaConf.create`` (a DictConfig is converted without resolving). ``source``: how the message names the
    file, e.g. ``"checkpoint runs/x/last.ckpt"``. ``base``: the allowlist (``MODEL_TARGETS`` for the ``model``
    node a loader builds); ``prefix``: the key path of ``config`` in its file, for the message.
    """
    if isinstance(config, Container):
        config = OmegaConf.to_container(config, resolve=False)
    allowed = trusted_targets(base)
    into = (
        " into a model (Trainer, loggers, callbacks, data modules are not parts of one)"
        if base == MODEL_TARGETS
        else ""
    )
    hint = (
        f"superdepth only builds its own classes and the torch optimisers / schedulers it lists "
        f"(superdepth.trusted_targets); trust a class of your own with {TRUSTED_TARGETS_ENV}=module.Class"
    )

    def refuse(path: str, what: str) -> None:
        raise error(f"{source}: refused: {path} {what}; {hint}")

    def walk(node: Any, path: str) -> None:
        if isinstance(node, Mapping):
            for key, value in node.items():
                child = _key_path(path, key)
                if isinstance(key, str) and "${" in key:
                    refuse(child, "is an interpolation in a key")
                if key == "_target_":
                    if not isinstance(value, str):
                        refuse(child, f"is a {type(value).__name__}, not the dotted name of a class")
                    if value not in allowed:
                        refuse(child, f"= {value!r} is not a class superdepth builds{into}")
                elif key in _HYDRA_FLAGS and not isinstance(value, (bool, str)):
                    refuse(child, f"is a {type(value).__name__}, not a flag")
                walk(value, child)
        elif isinstance(node, Sequence) and not isinstance(node, (str, bytes)):
            for index, value in enumerate(node):
                walk(value, _key_path(path, index))
        elif isinstance(node, str) and "${" in node:
            refuse(path or "<root>", f"= {node!r} is an interpolation (stored configs are saved resolved)")

    walk(config, prefix)
