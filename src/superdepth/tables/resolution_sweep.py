"""``make resolution-sweep``: the paper's Fig. 3, the depth metrics of each model as the input resolution grows.

Trains (or reuses) one run per model, resolution and seed of ``conf/tables/resolution_sweep.yaml``, evaluates
each with one protocol and writes ``<output>.md`` / ``.tex`` (per model a row per resolution, mean ± std over the
seeds, best per column in bold), ``.json``, ``.png`` (the relative change of each metric against the lowest
resolution, a panel per model, as in the paper's figure) and ``_curves.png`` (validation Abs Rel per run).

    python experiments/resolution_sweep.py [--resolutions "128x32 256x64"] [--experiment E] [--seeds 0 1]
        [KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from superdepth.tables.driver import group_overrides, merge_overrides, output_paths, run_driver, schedule_overrides
from superdepth.tables.formatting import DEPTH_COLUMNS, Column, aggregate_seeds, latex_table, markdown_table
from superdepth.tables.learning_curves import plot_learning_curves
from superdepth.tables.run_records import save_run_record
from superdepth.tables.runs import evaluate_run, run_dir_for, run_record, train_or_reuse

__all__ = [
    "SWEEP_COLUMNS",
    "main",
    "parse_resolutions",
    "plot_relative_change",
    "relative_change",
    "rows_by_model",
    "sweep_models",
    "sweep_runs",
]

log = logging.getLogger(__name__)

SWEEP_COLUMNS = (Column("resolution", "Resolution"), *DEPTH_COLUMNS)  # one table per model
# The figure's metrics (the paper's Fig. 3 leaves RMSE out of its plot).
PLOTTED = ("abs_rel", "sq_rel", "rmse_log", "a1", "a2", "a3")
_RESOLUTION = re.compile(r"^(\d+)x(\d+)$")


def parse_resolutions(value: str | Sequence[str]) -> list[str]:
    """``"192x64 256x96"``, ``"192x64,256x96"`` or a list -> ``["192x64", "256x96"]``, sorted by pixel count."""
    items = value.replace(",", " ").split() if isinstance(value, str) else [str(v) for v in value]
    if not items:
        raise ValueError("resolutions: give at least one WIDTHxHEIGHT, e.g. '192x64 256x96'")
    for item in items:
        if not _RESOLUTION.match(item):
            raise ValueError(f"resolutions: {item!r} is not WIDTHxHEIGHT (a conf/resolution group name, e.g. 256x96)")
    if len(set(items)) != len(items):
        raise ValueError(f"resolutions: {items} names a resolution twice")
    return sorted(items, key=lambda r: int(r.split("x")[0]) * int(r.split("x")[1]))


def relative_change(rows: Sequence[dict[str, Any]], keys: Sequence[str] = PLOTTED) -> list[dict[str, float]]:
    """Per row, ``100 * (value - first) / first`` for each metric key (percent against the first row)."""
    first = rows[0]
    return [{k: 100.0 * (row[k] - first[k]) / first[k] for k in keys} for row in rows]


def sweep_models(cfg: DictConfig) -> list[dict[str, str]]:
    """The models of the sweep: ``cfg.models`` (key, label, experiment), or the one ``cfg.experiment``."""
    if cfg.get("experiment"):
        label = str(cfg.experiment) + (f" ({cfg.upsampler})" if cfg.get("upsampler") else "")
        return [{"key": str(cfg.experiment), "label": label, "experiment": str(cfg.experiment)}]
    models = [dict(m) for m in cfg.get("models") or []]
    if not models:
        raise ValueError("resolution_sweep: `models` is empty and no --experiment is given")
    for number, model in enumerate(models):
        missing = [k for k in ("key", "label", "experiment") if not model.get(k)]
        if missing:
            raise ValueError(f"resolution_sweep: models[{number}] has no {', '.join(missing)} (it has {model})")
    keys = [m["key"] for m in models]
    if len(set(keys)) != len(keys):
        raise ValueError(f"resolution_sweep: models name a key twice: {keys}")
    return models


def sweep_runs(
    cfg: DictConfig, extra: Sequence[str], dry_run: bool = False, progress: bool = True
) -> list[dict[str, Any]]:
    """Train or reuse the run of every model at every resolution and evaluate it; one row per (model, resolution),
    in the models' order, each model's rows by resolution.

    With ``seeds`` (``--seeds 0 1``) every run trains once per seed (``seed=S``), all of the first seed first, and
    each row is the mean over the seeds with its spread (:func:`~superdepth.tables.formatting.aggregate_seeds`).
    """
    models = sweep_models(cfg)
    seeds = list(cfg.get("seeds") or [])
    if not seeds:
        return _sweep_runs_of_seed(cfg, models, extra, None, dry_run, progress)
    runs = []
    for seed in seeds:
        with_seed = merge_overrides(extra, [f"seed={int(seed)}"])
        runs += _sweep_runs_of_seed(cfg, models, with_seed, int(seed), dry_run, progress)
    if dry_run:
        return runs
    return aggregate_seeds(runs, [c.key for c in DEPTH_COLUMNS] + ["num_images"], group="group")


def _sweep_runs_of_seed(
    cfg: DictConfig,
    models: Sequence[dict[str, str]],
    extra: Sequence[str],
    seed: int | None,
    dry_run: bool,
    progress: bool,
) -> list[dict[str, Any]]:
    runtime = [] if progress else ["progress_bar=false"]
    resolutions = parse_resolutions(cfg.resolutions)
    upsampler = [f"upsampler={cfg.upsampler}"] if cfg.get("upsampler") else []
    schedule = schedule_overrides(cfg.schedule, cfg.trainer, "sweep")
    rows = []
    total = len(models) * len(resolutions)
    for model_number, model in enumerate(models):
        for number, resolution in enumerate(resolutions, start=model_number * len(resolutions) + 1):
            base = group_overrides(model["experiment"], cfg.data, resolution, cfg.trainer)
            overrides = merge_overrides(base, upsampler, schedule, extra)
            run_dir = run_dir_for(cfg.runs_dir, model["experiment"], overrides)
            log.info("[%d/%d] %s at %s%s: %s", number, total, model["label"], resolution,
                     "" if seed is None else f", seed {seed}", run_dir)  # fmt: skip
            metrics = train_or_reuse(run_dir, overrides, dry_run=dry_run, runtime=runtime)
            row: dict[str, Any] = {
                "model": model["label"],
                "model_key": model["key"],
                "resolution": resolution,
                "group": f"{model['key']}@{resolution}",
                "seed": seed,
                "run_dir": str(run_dir),
                "overrides": overrides,
            }
            if metrics is not None and not dry_run:
                protocol = OmegaConf.to_container(cfg.evaluation)
                evaluation = evaluate_run(run_dir, metrics["checkpoint"], protocol, progress)
                row.update(run_record(metrics), **evaluation["metrics"])
                save_run_record(run_dir, cfg.get("records_dir"))
            rows.append(row)
    return rows


def rows_by_model(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """The rows of each model (its label), in order."""
    grouped: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        # Rows of a sweep written before the models (one experiment) have no model: one group.
        grouped.setdefault(str(row.get("model", "")), []).append(row)
    return grouped


def plot_relative_change(rows: Sequence[dict[str, Any]], path: str | Path, title: str) -> None:
    """The paper's Fig. 3: relative change (%) of each metric against the lowest resolution, a panel per model."""
    import matplotlib  # here with the Agg switch: importing this module must not change the backend

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after matplotlib.use("Agg")

    columns = {c.key: c for c in DEPTH_COLUMNS}
    grouped = rows_by_model(rows)
    figure, axes = plt.subplots(1, len(grouped), figsize=(6.4 * len(grouped), 4.0), dpi=120, sharey=True, squeeze=False)
    for axis, (model, model_rows) in zip(axes[0], grouped.items()):
        change = relative_change(model_rows)
        x = range(len(model_rows))
        for key in PLOTTED:
            higher = columns[key].better == "higher"
            label = f"{columns[key].header} ({'higher' if higher else 'lower'} is better)"
            axis.plot(x, [c[key] for c in change], "-o" if higher else "--s", label=label)
        axis.axhline(0.0, color="grey", linewidth=0.8)
        axis.set_xticks(list(x), [r["resolution"] for r in model_rows])
        axis.set_xlabel("input resolution")
        axis.set_ylabel(f"change against {model_rows[0]['resolution']} (%)")
        axis.set_title(model)
        axis.grid(alpha=0.3)
    axes[0][0].legend(ncol=2, fontsize="small")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)


def write_sweep(rows: Sequence[dict[str, Any]], cfg: DictConfig, command: str, wall_time_s: float) -> list[str]:
    """Write ``<output>.md`` (a table per model), ``.tex``, ``.json``, ``.png`` and the learning curves."""
    md_path, tex_path, json_path, png_path = output_paths(cfg.output, ".md", ".tex", ".json", ".png")
    protocol = cfg.evaluation
    grouped = rows_by_model(rows)
    models = ", ".join(grouped)
    runs = "; ".join(
        f"{model}: " + ", ".join(f"{r['resolution']} {r['global_step']} steps in {r['wall_time_s'] / 60:.1f} min"
                                 for r in model_rows)
        for model, model_rows in grouped.items()
    )  # fmt: skip
    notes = [
        f"{models} on the {cfg.data} test split ({int(rows[0].get('num_images', 0))} images), crop {protocol.crop}, "
        f"cap {protocol.max_depth:g} m, {'median scaling' if protocol.median_scaling else 'metric scale'}; "
        "every run trained for the same number of epochs. Bold: the best resolution of each model.",
        f"Training: {runs}. Made by `{command}` in {wall_time_s / 60:.1f} min in all. Plot: `{png_path.name}`; "
        f"learning curves: `{Path(str(cfg.output)).name}_curves.png`.",
    ]
    if len(rows[0].get("seeds") or []) > 1:  # one seed has no spread
        notes.insert(
            1,
            f"Mean ± standard deviation over seeds {', '.join(str(s) for s in rows[0]['seeds'])} (training times: "
            "the first seed); bold only where a mean beats every other resolution's by more than the two spreads "
            "together.",
        )
    sections = [f"### {model}\n\n{markdown_table(SWEEP_COLUMNS, model_rows)}" for model, model_rows in grouped.items()]
    md_path.write_text("\n".join(sections) + "\n" + "\n\n".join(notes) + "\n")
    tex_path.write_text(
        "\n".join(
            latex_table(
                SWEEP_COLUMNS,
                model_rows,
                caption=f"Effect of the input resolution ({model}, {cfg.data} test split, {protocol.crop} crop).",
                label=f"fig:highres-compare-{model_rows[0]['model_key']}",
            )
            for model, model_rows in grouped.items()
        )
    )
    plot_relative_change(rows, png_path, f"Metrics against input resolution on {cfg.data}")
    record = {
        "rows": list(rows),
        "relative_change_percent": {model: relative_change(model_rows) for model, model_rows in grouped.items()},
        "protocol": OmegaConf.to_container(protocol),
        "command": command,
        "wall_time_s": round(wall_time_s, 1),
    }
    json_path.write_text(json.dumps(record, indent=2) + "\n")
    written = [str(md_path), str(tex_path), str(json_path), str(png_path)]
    # Every seed's run draws its own line, in its (model, resolution)'s colour.
    members = [(row, member) for row in rows for member in row.get("runs") or [row]]
    curve_runs = [
        {"curve": f"{row['model']} {row['resolution']}", **member} for row, member in members if member.get("run_dir")
    ]
    (curves_path,) = output_paths(cfg.output, "_curves.png")
    title = f"Validation Abs Rel during training ({cfg.data})"
    if plot_learning_curves(curve_runs, curves_path, label="curve", title=title):
        written.append(str(curves_path))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``experiments/resolution_sweep.py``; returns the exit status."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--resolutions", help="space- or comma-separated WIDTHxHEIGHT groups of conf/resolution")
    parser.add_argument("--upsampler", help="upsampler group (conf/upsampler); default: the experiment's own")
    parser.add_argument(
        "--experiment", help="sweep this experiment (conf/experiment) alone instead of the config's models"
    )
    parser.add_argument(
        "--seeds", nargs="+", type=int, help="train every run once per seed, mean ± std (default: the config's 0 1)"
    )
    keys = ("data", "resolutions", "upsampler", "experiment", "trainer", "schedule", "runs_dir", "output", "seeds")
    return run_driver(
        "resolution_sweep",
        "resolution_sweep",
        parser,
        keys,
        sweep_runs,
        write_sweep,
        lambda rows: markdown_table(SWEEP_COLUMNS, rows),
        argv,
    )
