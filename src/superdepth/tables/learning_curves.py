"""Learning curves beside a table: the validation metric against the training step, one line per row.

A table says where each variant ended; the curves say whether it had converged, and how far the seeds spread on
the way. They are read from each run's TensorBoard events (``<run_dir>/tensorboard``, the default logger), so a
reused run draws its curve without retraining; a run restored from its record has no events and draws it from the
record's ``scalars.json`` (:mod:`superdepth.tables.run_records`); a run logged elsewhere (``logger=csv``) has no
curve and is named in the figure's log line instead.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["SCALARS_FILE", "plot_learning_curves", "read_scalar"]

log = logging.getLogger(__name__)

# A restored run's scalars, in place of its TensorBoard events (superdepth.tables.run_records writes it).
SCALARS_FILE = "scalars.json"


def read_scalar(
    run_dir: str | Path, tag: str = "val/abs_rel", wall_times: bool = False
) -> list[tuple[int, float]] | list[tuple[int, float, float]]:
    """``(step, value)`` of every ``tag`` event in ``<run_dir>/tensorboard``, by step; ``[]`` without events.

    ``wall_times=True``: ``(step, value, wall_time)`` triples, ``wall_time`` the event's (seconds since the
    epoch, when the logger wrote it). Of several events at one step (a resumed run) the last one read is kept."""
    # TensorBoard's reader imports in ~1 s; only the drivers that draw curves pay it.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    folder = Path(run_dir) / "tensorboard"
    if not folder.is_dir():
        return _recorded_scalar(Path(run_dir), tag, wall_times)
    accumulator = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    accumulator.Reload()
    if tag not in accumulator.Tags().get("scalars", []):
        return []
    if wall_times:
        events = {int(e.step): (int(e.step), float(e.value), float(e.wall_time)) for e in accumulator.Scalars(tag)}
        return [events[step] for step in sorted(events)]
    by_step = {int(event.step): float(event.value) for event in accumulator.Scalars(tag)}
    return sorted(by_step.items())


def plot_learning_curves(
    runs: Sequence[Mapping[str, Any]],
    path: str | Path,
    tag: str = "val/abs_rel",
    label: str = "method",
    title: str = "",
) -> Path | None:
    """Draw ``tag`` against the step for every run (``run_dir``, ``label``; several runs of one label, e.g. its
    seeds, share a colour) into ``path`` (PNG), and its numbers into ``path`` with ``.json``; ``None`` when no
    run has the scalar."""
    curves = [(str(run[label]), run.get("seed"), read_scalar(run["run_dir"], tag)) for run in runs]
    missing = [name for name, _, points in curves if not points]
    if missing:
        log.info("learning curves: no %s events for %s", tag, ", ".join(missing))
    curves = [c for c in curves if c[2]]
    if not curves:
        return None
    # Here with the Agg switch: importing this module must not change the backend.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after matplotlib.use("Agg")
    from matplotlib.lines import Line2D

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    colours: dict[str, Any] = {}
    # A colour per row, a line style per seed: the seeds of a row are told apart where their curves cross.
    seeds = sorted({seed for _, seed, _ in curves if seed is not None})
    styles = {seed: ("-", "--", ":", "-.")[i % 4] for i, seed in enumerate(seeds)}
    figure, axes = plt.subplots(figsize=(7, 4.5))
    for name, seed, points in curves:
        first = name not in colours
        colour = colours.setdefault(name, f"C{len(colours) % 10}")
        steps, values = zip(*points)
        axes.plot(
            steps,
            values,
            color=colour,
            linestyle=styles.get(seed, "-"),
            marker="o",
            markersize=3,
            linewidth=1.2,
            label=name if first else None,
        )
    axes.set_xlabel("training step")
    axes.set_ylabel(tag)
    axes.set_title(title or f"{tag} during training")
    axes.grid(True, linewidth=0.3)
    rows_legend = axes.legend(loc="upper right", fontsize=8)
    if len(seeds) > 1:
        handles = [Line2D([], [], color="grey", linestyle=styles[seed]) for seed in seeds]
        axes.legend(handles, [f"seed {seed}" for seed in seeds], loc="upper center", fontsize=8)
        axes.add_artist(rows_legend)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    record = [
        {"label": name, "seed": seed, "steps": [s for s, _ in p], tag: [v for _, v in p]} for name, seed, p in curves
    ]
    path.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n")
    return path


def _recorded_scalar(run_dir: Path, tag: str, wall_times: bool) -> list[Any]:
    """``tag`` of a restored run's ``scalars.json`` (``{tag: [[step, value, wall_time], ...]}``); ``[]`` without."""
    path = run_dir / SCALARS_FILE
    if not path.is_file():
        return []
    try:
        rows = json.loads(path.read_text()).get(tag) or []
        # null: a non-finite value, as TensorBoard would not draw it either
        points = [(int(step), float(value), float(wall)) for step, value, wall in rows if value is not None]
    except (json.JSONDecodeError, AttributeError, TypeError, ValueError) as error:
        raise ValueError(f"{path}: not a scalars record ({error}); remove it, or restore the run again") from error
    return points if wall_times else [(step, value) for step, value, _ in points]
