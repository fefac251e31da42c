"""Wall time to a validation accuracy: ``python -m superdepth.bench time-to-accuracy [--threshold 0.25] [k=v ...]``
(``make time-to-accuracy ARGS="..."``).

Trains ``experiment=quick`` (plus the given Hydra overrides) with ``python -m superdepth.train`` in a subprocess,
into ``runs/time_to_accuracy/<date_time>`` unless ``--run-dir``; ``--from-run DIR`` reads a finished run instead.
The answer comes from the run's TensorBoard events alone: the first ``val/abs_rel`` event at or below the
threshold, its wall time less the training start. The training start is the earliest event of the run's
TensorBoard files: the logger opens them just before ``trainer.fit``, after the interpreter's start-up and the
imports, so the time counts the data setup, Lightning's sanity check, training and every validation on the way.
The data is prepared (the synthetic world rendered, resized caches made) before the training is launched, so a
first run does not count the rendering. The seconds from the launch of the subprocess are reported beside.

Writes ``time_to_accuracy.json`` (every validation: step, seconds, value; the crossing; the best value) and
``time_to_accuracy.png`` (the value against wall time) into ``--out`` (default: the run folder). Exit status 0
when the threshold was reached, 1 when it was not (the message names the best value reached) or the training
failed, 2 for a usage error.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from superdepth.tables.learning_curves import read_scalar

__all__ = ["crossing", "main", "plot_curve", "read_curve", "training_start"]

DEFAULT_THRESHOLD = 0.25
DEFAULT_TAG = "val/abs_rel"
EXPERIMENT = "experiment=quick"


def training_start(run_dir: str | Path) -> tuple[float | None, int]:
    """The earliest wall time (seconds since the epoch) of any event in ``<run_dir>/tensorboard`` and the number
    of processes that wrote event files there (a file is named ``events.out.tfevents.<time>.<host>.<pid>.<n>``;
    more than one process: the run was resumed); ``(None, 0)`` without any."""
    # TensorBoard's reader imports in ~1 s; `time-to-accuracy --help` needs none of it.
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    folder = Path(run_dir) / "tensorboard"
    files = sorted(folder.glob("events.out.tfevents.*")) if folder.is_dir() else []
    earliest = None
    for path in files:
        for event in EventFileLoader(str(path)).Load():
            if earliest is None or event.wall_time < earliest:
                earliest = float(event.wall_time)
    writers = {tuple(path.name.split(".")[4:-1]) for path in files}
    return earliest, len(writers)


def read_curve(run_dir: str | Path, tag: str = DEFAULT_TAG) -> dict[str, Any]:
    """``tag`` against wall time from the run's events: ``points`` (``step``, ``seconds`` since
    :func:`training_start`, ``value``, ``wall_time``), ``training_start``, ``sessions`` (the processes that
    wrote the events)."""
    start, sessions = training_start(run_dir)
    points = [
        {"step": step, "seconds": wall - start, "value": value, "wall_time": wall}
        for step, value, wall in read_scalar(run_dir, tag, wall_times=True)
    ]
    return {"tag": tag, "training_start": start, "sessions": sessions, "points": points}


def crossing(points: Sequence[dict[str, Any]], threshold: float) -> dict[str, Any] | None:
    """The first point (by step) whose finite ``value`` is at or below ``threshold`` (lower is better), or ``None``."""
    for point in sorted(points, key=lambda p: p["step"]):
        if math.isfinite(point["value"]) and point["value"] <= threshold:
            return dict(point)
    return None


def _best(points: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    finite = [p for p in points if math.isfinite(p["value"])]
    return dict(min(finite, key=lambda p: (p["value"], p["step"]))) if finite else None


def plot_curve(record: dict[str, Any], path: str | Path) -> Path:
    """Draw the curve of ``record`` (:func:`read_curve` with ``threshold`` and ``reached``) into ``path`` (PNG)."""
    # Here with the Agg switch: importing this module must not change the backend.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after matplotlib.use("Agg")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(figsize=(7, 4.5))
    seconds = [p["seconds"] for p in record["points"]]
    values = [p["value"] for p in record["points"]]
    axes.plot(seconds, values, marker="o", markersize=3, linewidth=1.2, label=record["tag"])
    axes.axhline(
        record["threshold"], color="C3", linewidth=0.8, linestyle="--", label=f"threshold {record['threshold']:g}"
    )
    reached = record.get("reached")
    if reached:
        axes.axvline(reached["seconds"], color="C2", linewidth=0.8, linestyle=":")
        axes.annotate(
            f"{reached['seconds']:.0f} s (step {reached['step']})",
            (reached["seconds"], reached["value"]),
            textcoords="offset points",
            xytext=(6, 8),
            fontsize=8,
        )
    axes.set_xlim(left=0)
    axes.set_xlabel("wall time since the training start (s)")
    axes.set_ylabel(record["tag"])
    axes.set_title(f"time to {record['tag']} <= {record['threshold']:g}")
    axes.grid(True, linewidth=0.3)
    axes.legend(loc="best", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def _prepare_data(overrides: Sequence[str]) -> None:
    """``prepare_data()`` of the run's data module (render the synthetic world, make resized caches) here, so
    that the timed training finds it done."""
    # Hydra, the config and the data modules import torch and Lightning (seconds): only when training.
    import hydra
    from hydra import compose, initialize_config_dir  # Hydra: same reason

    from superdepth.config import CONF_DIR  # imports Hydra: same reason

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=list(overrides))
    hydra.utils.instantiate(cfg.data).prepare_data()


def _train(run_dir: Path, overrides: Sequence[str]) -> tuple[int, float]:
    """Train into ``run_dir``; the exit status and the launch's wall time."""
    # The train-or-reuse module imports the evaluation (torch): only when training.
    from superdepth.tables.runs import train_command

    command = train_command(run_dir, overrides)
    print("training:", " ".join(command), flush=True)
    launched = time.time()
    completed = subprocess.run(command, env={**os.environ, "HYDRA_FULL_ERROR": "1"}, check=False)
    return completed.returncode, launched


def _describe(point: dict[str, Any], tag: str) -> str:
    return f"{tag} {point['value']:.4f} at step {point['step']}, {point['seconds']:.1f} s after the training start"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="superdepth-bench time-to-accuracy",
        description="Train experiment=quick (with the given Hydra overrides) and report the wall time from the "
        "training start to the first validation at or below --threshold, read from the run's TensorBoard events; "
        "writes time_to_accuracy.{json,png}. Exit status 1 when the threshold is not reached.",
    )
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of the training, e.g. trainer.max_steps=400")
    parser.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD, help="default 0.25 (lower is better)")
    parser.add_argument("--tag", default=DEFAULT_TAG, help=f"the TensorBoard scalar (default {DEFAULT_TAG})")
    parser.add_argument("--run-dir", default=None, help="where to train (default runs/time_to_accuracy/<date_time>)")
    parser.add_argument("--from-run", default=None, help="read this finished run's events instead of training")
    parser.add_argument("--out", default=None, help="where the .json and .png go (default: the run folder)")
    parser.add_argument("--no-prepare", action="store_true", help="do not prepare the data before the launch")
    args = parser.parse_args(argv)
    for override in args.overrides:
        if "=" not in override and not override.startswith("~"):
            parser.error(f"{override!r} is not a Hydra override (KEY=VALUE)")
    if args.from_run and (args.overrides or args.run_dir):
        parser.error("--from-run reads a finished run: no overrides or --run-dir with it")
    if not math.isfinite(args.threshold):
        parser.error("--threshold must be a finite number")
    loggers = [o.split("=", 1)[1] for o in args.overrides if o.startswith("logger=")]
    if loggers and "tensorboard" not in loggers[-1]:
        parser.error(f"logger={loggers[-1]}: the wall times are read from TensorBoard events; keep logger=tensorboard")

    launched = None
    command_overrides: list[str] = []
    if args.from_run:
        run_dir = Path(args.from_run)
        if not run_dir.is_dir():
            parser.error(f"--from-run {run_dir}: no such folder")
    else:
        run_dir = Path(args.run_dir or Path("runs/time_to_accuracy") / time.strftime("%Y-%m-%d_%H-%M-%S"))
        if run_dir.exists() and any(run_dir.iterdir()):
            parser.error(f"--run-dir {run_dir}: not empty; the wall times need a fresh run (or use --from-run)")
        experiment = [] if any(o.startswith("experiment=") for o in args.overrides) else [EXPERIMENT]
        command_overrides = [*experiment, *args.overrides]
        if not args.no_prepare:
            try:
                _prepare_data(command_overrides)
            except Exception as error:  # a bad override or data folder: one line, as the entry points do
                if os.environ.get("SUPERDEPTH_DEBUG", "") not in ("", "0"):
                    raise
                print(f"superdepth-bench time-to-accuracy: error: {type(error).__name__}: {error}", file=sys.stderr)
                return 2
        status, launched = _train(run_dir, command_overrides)
        if status != 0:
            print(f"time-to-accuracy: training exited with status {status} in {run_dir}", file=sys.stderr)
            return status if status == 2 else 1

    curve = read_curve(run_dir, args.tag)
    points = curve["points"]
    reached = crossing(points, args.threshold)
    best = _best(points)
    record = {
        "run_dir": str(run_dir),
        "overrides": command_overrides or None,
        **curve,
        "threshold": args.threshold,
        "reached": reached,
        "seconds_to_threshold": reached["seconds"] if reached else None,
        "seconds_from_launch_to_threshold": (
            reached["wall_time"] - launched if reached and launched is not None else None
        ),
        "launched_at": launched,
        "best": best,
        "validations": len(points),
    }
    out = Path(args.out) if args.out else run_dir
    out.mkdir(parents=True, exist_ok=True)
    (out / "time_to_accuracy.json").write_text(json.dumps(record, indent=2) + "\n")
    if not points:
        print(
            f"time-to-accuracy: no {args.tag} events in {run_dir / 'tensorboard'} (did validation run, with "
            "logger=tensorboard?)",
            file=sys.stderr,
        )
        return 1
    plot_curve(record, out / "time_to_accuracy.png")
    if curve["sessions"] > 1:
        print(
            f"time-to-accuracy: {run_dir / 'tensorboard'} holds the events of {curve['sessions']} processes (a "
            "resumed run): the wall time counts the time between them",
            file=sys.stderr,
        )
    if reached is None:
        print(
            f"time-to-accuracy: {args.tag} never reached {args.threshold:g} in {len(points)} validation(s) over "
            f"{points[-1]['seconds']:.1f} s; best {_describe(best, args.tag) if best else 'none (all non-finite)'} "
            f"({out / 'time_to_accuracy.json'})",
            file=sys.stderr,
        )
        return 1
    from_launch = record["seconds_from_launch_to_threshold"]
    print(
        f"time-to-accuracy: {args.tag} <= {args.threshold:g} after {reached['seconds']:.1f} s from the training "
        f"start ({reached['value']:.4f} at step {reached['step']}"
        + (f"; {from_launch:.1f} s from the launch" if from_launch is not None else "")
        + f"); {out / 'time_to_accuracy.png'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
