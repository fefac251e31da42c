"""Train-or-reuse for the table drivers: one training run per override list, in a folder named by its hash.

A run is identified by its Hydra overrides (order does not matter). Its folder is
``<runs_root>/<prefix>-<hash>``, so the ablation table and the resolution sweep share the runs they have in
common (the 256x96 baseline is both), and a smoke run with ``trainer.max_steps=5`` never overwrites a real one.

- A finished run (``metrics.json`` present) is reused as it is.
- An unfinished one (``checkpoints/last.ckpt`` but no ``metrics.json``: a crash, Ctrl-C, a preempted job) is
  resumed with ``ckpt_path=last``, so nothing trained is lost.
- Training runs in a subprocess (``python -m superdepth.train``), so that Lightning's DDP launcher re-runs the
  training entry point, not the driver, and a failed run leaves the driver with a clear message.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shlex
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir

from superdepth.config import CONF_DIR, check_train_config, configured_world_size, per_process_batch_size
from superdepth.errors import ConfigError, one_line
from superdepth.run_folder import LAST_NAME, PREVIOUS_NAME

__all__ = [
    "RUN_SPEC_FILE",
    "RunFailedError",
    "check_run_config",
    "evaluate_run",
    "evaluation_dir",
    "evaluation_overrides",
    "override_key",
    "portable_path",
    "run_record",
    "run_dir_for",
    "run_key",
    "train_command",
    "train_or_reuse",
]

log = logging.getLogger(__name__)

RUN_SPEC_FILE = "table_run.json"


class RunFailedError(RuntimeError):
    """A training or evaluation run of a table driver did not finish."""


def portable_path(path: str | Path) -> str:
    """``path`` relative to the working directory when it lies below it (Lightning reports absolute paths),
    so that an ``init_from=`` override, and the run folder named by its hash, survive moving the checkout."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def run_key(overrides: Sequence[str]) -> str:
    """A short stable hash of an override list, independent of its order."""
    text = "\n".join(sorted(str(o) for o in overrides))
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def run_dir_for(runs_root: str | Path, prefix: str, overrides: Sequence[str]) -> Path:
    """``<runs_root>/<prefix>-<hash of overrides>``."""
    return Path(runs_root) / f"{prefix}-{run_key(overrides)}"


def train_command(
    run_dir: Path, overrides: Sequence[str], resume: bool = False, runtime: Sequence[str] = ()
) -> list[str]:
    """The ``python -m superdepth.train`` command line of one run (``runtime``: overrides that do not change
    what is trained, e.g. ``progress_bar=false``)."""
    command = [sys.executable, "-m", "superdepth.train", *overrides, *runtime, f"hydra.run.dir={run_dir}"]
    if resume:
        command.append("ckpt_path=last")
    return command


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise RunFailedError(f"{path}: not valid JSON ({error}); remove the file to redo this step") from error


def train_or_reuse(
    run_dir: str | Path, overrides: Sequence[str], dry_run: bool = False, runtime: Sequence[str] = ()
) -> dict[str, Any] | None:
    """Train the run of ``overrides`` in ``run_dir`` unless it is finished; returns its ``metrics.json``.

    ``runtime`` overrides are passed to the training but are not part of the run's identity.
    With ``dry_run`` prints the command instead and returns the metrics only of an already finished run.
    Raises ``RunFailedError`` when the training exits non-zero or ``run_dir`` holds a different run.
    """
    run_dir = Path(run_dir)
    overrides = [str(o) for o in overrides]
    spec_path = run_dir / RUN_SPEC_FILE
    if spec_path.is_file():
        recorded = _read_json(spec_path).get("overrides")
        if sorted(recorded or []) != sorted(overrides):
            raise RunFailedError(
                f"{run_dir} holds a different run ({spec_path}: {recorded}), not {overrides}. "
                "Remove the folder or give the driver another --runs-dir."
            )
    metrics_path = run_dir / "metrics.json"
    if metrics_path.is_file():
        log.info("reusing the finished run %s", run_dir)
        return _read_json(metrics_path)
    check_run_config(run_dir, overrides)
    # last-previous.ckpt alone: a kill between the two renames of a checkpoint write (superdepth.checkpoint_io).
    resume = any((run_dir / "checkpoints" / name).is_file() for name in (LAST_NAME, PREVIOUS_NAME))
    command = train_command(run_dir, overrides, resume=resume, runtime=runtime)
    if dry_run:
        print(shlex.join(command))
        return None
    if not resume:  # a resumed run has its weights in its own last checkpoint
        _check_init_checkpoint(run_dir, overrides)
    run_dir.mkdir(parents=True, exist_ok=True)
    spec_path.write_text(json.dumps({"overrides": overrides}, indent=2) + "\n")
    log.info("%s %s", "resuming" if resume else "training", run_dir)
    completed = subprocess.run(command, env={**os.environ, "HYDRA_FULL_ERROR": "1"}, check=False)
    if completed.returncode != 0 or not metrics_path.is_file():
        raise RunFailedError(
            f"training exited with status {completed.returncode} in {run_dir} (log: {run_dir / 'train.log'}). "
            "Run the same driver command again to resume it from its last checkpoint."
        )
    return _read_json(metrics_path)


def check_run_config(run_dir: str | Path, overrides: Sequence[str]) -> None:
    """Compose the training config of a run's ``overrides`` here and make the checks that training makes before it
    reads any data (:func:`~superdepth.config.check_train_config`, the total batch over the configured
    processes): a misspelt key or group, or a batch that the processes do not divide, is one ``ConfigError``
    naming the run before a training process starts or its folder is made (the dry run makes them too).
    A dry run's placeholder ``init_from=<best checkpoint of ...>`` is left out: that run's checkpoint is unknown."""
    kept = [o for o in overrides if not (override_key(o) == "init_from" and o.partition("=")[2].startswith("<"))]
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose("train", overrides=kept)
    except Exception as error:  # Hydra's composition and override-grammar errors: the user's overrides
        raise ConfigError(f"{run_dir}: its training config does not compose ({one_line(error)})") from None
    try:
        check_train_config(cfg)
        world_size = configured_world_size(cfg)
        if world_size is not None:
            per_process_batch_size(int(cfg.data.batch_size), world_size)
    except ConfigError as error:
        raise ConfigError(f"{run_dir}: {error}") from None


def override_key(override: str) -> str:
    """The config key an override sets: ``trainer.max_steps=5`` -> ``trainer.max_steps``, ``+a.b=1`` -> ``a.b``."""
    key = override.split("=", 1)[0]
    return key.lstrip("+~").removeprefix("override ").strip()


def _check_init_checkpoint(run_dir: Path, overrides: Sequence[str]) -> None:
    """A run that starts from another's checkpoint (``init_from=``) needs that file before it trains; a run
    restored from its record (:mod:`superdepth.tables.run_records`) has none."""
    for override in overrides:
        key, _, value = override.partition("=")
        if key.lstrip("+~") == "init_from" and value not in ("", "null") and not Path(value).is_file():
            raise RunFailedError(
                f"{run_dir} starts from init_from={value}, which does not exist: its run was restored from a "
                "record without checkpoints, or moved. Restore this run's record too, or remove the folder of "
                f"the run that wrote {value} to train it again"
            )


def _override_value(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_override_value(v) for v in value) + "]"
    return str(value)


# Per evaluation task: the folder in the run dir, the result file.
_EVALUATIONS = {"depth": ("eval", "depth_metrics.json"), "odometry": ("eval_odometry", "odometry_metrics.json")}


def _evaluation(task: str) -> Any:
    """The evaluation function of ``task``."""
    # The evaluation tasks import torch (~2 s): kept off the drivers' start-up (--help, a dry run).
    from superdepth.evaluation.depth import evaluate_depth
    from superdepth.evaluation.odometry import evaluate_odometry  # same reason

    return {"depth": evaluate_depth, "odometry": evaluate_odometry}[task]


def evaluation_dir(run_dir: str | Path, task: str = "depth") -> Path:
    """Where :func:`evaluate_run` writes a run's evaluation of ``task``: ``<run_dir>/eval`` or ``eval_odometry``."""
    if task not in _EVALUATIONS:
        raise ValueError(f"evaluate_run: task must be one of {sorted(_EVALUATIONS)}, got {task!r}")
    return Path(run_dir) / _EVALUATIONS[task][0]


def evaluation_overrides(
    run_dir: str | Path,
    checkpoint: str | Path,
    protocol: Mapping[str, Any],
    progress: bool = True,
    task: str = "depth",
    overrides: Sequence[str] = (),
) -> list[str]:
    """The ``superdepth-eval`` (``conf/eval.yaml``) overrides of :func:`evaluate_run`, e.g. for a dry run's
    ``python -m superdepth.evaluate ...`` line."""
    output_dir = evaluation_dir(run_dir, task)
    return [
        f"task={task}",
        f"checkpoint={checkpoint}",
        f"output_dir={output_dir}",
        f"progress_bar={str(progress).lower()}",
        *(f"{k}={_override_value(v)}" for k, v in protocol.items()),
        *(str(o) for o in overrides),
    ]


def evaluate_run(
    run_dir: str | Path,
    checkpoint: str | Path,
    protocol: Mapping[str, Any],
    progress: bool = True,
    task: str = "depth",
    overrides: Sequence[str] = (),
) -> dict[str, Any]:
    """``superdepth-eval task=<task>`` of ``checkpoint`` under ``protocol`` (keys of ``conf/eval.yaml``: crop,
    max_depth, align, ...), written to ``<run_dir>/eval`` (depth) or ``<run_dir>/eval_odometry``; reused when its
    result file scored the same checkpoint under the same protocol with the same ``overrides``.

    ``overrides``: further ``conf/eval.yaml`` overrides that are not part of the protocol record, e.g. the
    evaluation data of the odometry table (``data=synthetic_odometry``, ``data.world.odometry_frames=300``);
    recorded in the result file as ``overrides`` when there are any.
    """
    output_dir = evaluation_dir(run_dir, task)
    _, result_name = _EVALUATIONS[task]
    result_path = output_dir / result_name
    overrides = [str(o) for o in overrides]
    if result_path.is_file():
        previous = _read_json(result_path)
        same_protocol = all(previous.get("protocol", {}).get(k) == v for k, v in protocol.items())
        if previous.get("source") == str(checkpoint) and same_protocol and previous.get("overrides", []) == overrides:
            return previous
    if not Path(checkpoint).is_file():
        # A run restored from its record keeps its scores, not its weights: only the recorded protocol is answered.
        raise RunFailedError(
            f"{run_dir}: no checkpoint {checkpoint} to evaluate under this protocol ({dict(protocol)}); the run was "
            "restored from a record without checkpoints, or its folder lost them: drop the eval.* overrides to use "
            "the recorded scores, or remove the run folder to retrain it"
        )
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=evaluation_overrides(run_dir, checkpoint, protocol, progress, task, overrides))
    result = _evaluation(task)(cfg)
    if overrides:
        result = {**result, "overrides": overrides}
        result_path.write_text(json.dumps(result, indent=2) + "\n")
    return result


def run_record(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """What a table row keeps of a run's ``metrics.json``: resolution, checkpoint, steps, wall time, where and in
    what precision it trained, with which code and when (``None`` for a run recorded before ``metrics.json`` named
    its machine, its code or its date)."""
    return {
        "resolution": metrics["config"]["resolution"],
        "checkpoint": metrics["checkpoint"],
        "global_step": metrics["global_step"],
        "wall_time_s": metrics["wall_time_s"],
        "host": metrics.get("host"),
        "precision": metrics["config"].get("precision"),
        "code": metrics.get("code"),
        "finished_at": metrics.get("finished_at"),
    }
