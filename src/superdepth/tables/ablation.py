"""``make ablation-table``: the paper's Table 1 ablation (Ours, Ours-SP, Ours-FA, Ours-SP+FA) and the row a monodepth2
user compares against (Godard + full-res loss).

Trains (or reuses, or resumes) the variants of ``conf/tables/ablation.yaml``, evaluates each best
checkpoint with one protocol (``evaluation:``) and writes ``<output>.md``, ``<output>.tex`` (the paper's
column layout, best value per column in bold) and ``<output>.json`` (every number, run dir, checkpoint and
wall time). The FA variants fine-tune the best checkpoint of their base variant, each trained right
after it (:func:`training_order`).

    python experiments/ablation_table.py [--data D] [--resolution R] [--trainer T] [KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

from omegaconf import DictConfig, OmegaConf

from superdepth.tables.driver import group_overrides, merge_overrides, output_paths, run_driver, schedule_overrides
from superdepth.tables.formatting import DEPTH_COLUMNS, Column, aggregate_seeds, latex_table, markdown_table
from superdepth.tables.learning_curves import plot_learning_curves
from superdepth.tables.paper_comparison import check_paper_numbers, compare_orderings, comparison_markdown
from superdepth.tables.run_records import save_run_record
from superdepth.tables.runs import (
    check_run_config,
    evaluate_run,
    portable_path,
    run_dir_for,
    run_record,
    train_command,
    train_or_reuse,
)

__all__ = [
    "ABLATION_COLUMNS",
    "ablation_runs",
    "constant_depth_note",
    "main",
    "training_notes",
    "training_order",
    "write_ablation_table",
]

log = logging.getLogger(__name__)

ABLATION_COLUMNS = (
    Column("method", "Method"),
    Column("resolution", "Resolution"),
    Column("dataset", "Dataset"),
    Column("train", "Train"),
    *DEPTH_COLUMNS,
)


def ablation_runs(
    cfg: DictConfig, extra: Sequence[str], dry_run: bool = False, progress: bool = True
) -> list[dict[str, Any]]:
    """Train or reuse every variant, evaluate it; one row per variant (``None`` metrics in a dry run).

    With ``seeds`` (``--seeds 0 1``) every variant trains once per seed (``seed=S``; a fine-tune starts from its
    base variant's run of the same seed), and each row is the mean over the seeds with its spread
    (:func:`~superdepth.tables.formatting.aggregate_seeds`).
    """
    _paper_numbers(cfg)  # a mistyped number is refused before hours of training, not after
    seeds = list(cfg.get("seeds") or [])
    if not seeds:
        return _ablation_runs_of_seed(cfg, extra, None, dry_run, progress)
    runs = []
    for seed in seeds:
        runs += _ablation_runs_of_seed(cfg, merge_overrides(extra, [f"seed={int(seed)}"]), int(seed), dry_run, progress)
    if dry_run:
        return runs
    return aggregate_seeds(runs, [c.key for c in DEPTH_COLUMNS] + ["num_images"])


def _ablation_runs_of_seed(
    cfg: DictConfig, extra: Sequence[str], seed: int | None, dry_run: bool, progress: bool
) -> list[dict[str, Any]]:
    runtime = [] if progress else ["progress_bar=false"]
    finished: dict[str, dict[str, Any] | None] = {}
    rows: dict[int, dict[str, Any]] = {}
    variants = list(cfg.variants)
    for number, index in enumerate(training_order(variants), start=1):
        variant = variants[index]
        base = group_overrides(variant.experiment, cfg.data, cfg.resolution, cfg.trainer)
        init = []
        if variant.get("init_from"):
            parent = finished[variant.init_from]
            source = portable_path(parent["checkpoint"]) if parent else f"<best checkpoint of {variant.init_from}>"
            init = [f"init_from={source}"]
        overrides = merge_overrides(base, schedule_overrides(cfg.schedule, cfg.trainer, variant.stage), init, extra)
        run_dir = run_dir_for(cfg.runs_dir, str(variant.experiment), overrides)
        log.info("[%d/%d] %s: %s", number, len(variants), variant.label, run_dir)
        if dry_run and _parent_missing(variant, finished):
            check_run_config(run_dir, overrides)
            print(shlex.join(train_command(run_dir, overrides, runtime=runtime)))
            finished[variant.key] = None
            continue
        metrics = train_or_reuse(run_dir, overrides, dry_run=dry_run, runtime=runtime)
        finished[variant.key] = metrics
        row: dict[str, Any] = {
            "key": variant.key,
            "method": variant.label,
            "dataset": cfg.dataset_labels.get(cfg.data, cfg.data),
            "train": "S",
            "seed": seed,
            "run_dir": str(run_dir),
            "overrides": overrides,
        }
        rows[index] = row
        if metrics is None or dry_run:
            continue
        evaluation = evaluate_run(run_dir, metrics["checkpoint"], OmegaConf.to_container(cfg.evaluation), progress)
        row.update(
            run_record(metrics), constant_depth_baseline=metrics.get("constant_depth_baseline"), **evaluation["metrics"]
        )
        save_run_record(run_dir, cfg.get("records_dir"))
    return [rows[index] for index in sorted(rows)]  # the table's rows in the config's order


def training_order(variants: Sequence[Mapping[str, Any]]) -> list[int]:
    """Indices of ``variants`` in the order they train: every fine-tune right after the variant it starts from
    (``init_from``), the others in the config's order.

    A table stopped half way (a machine taken back) then leaves fine-tunes trained beside their bases, not bases
    whose fine-tunes still need the base's checkpoint: run records keep no checkpoints, so on another machine a
    recorded base without its fine-tune would have to train again. Raises ``ValueError`` where ``init_from`` does
    not name an earlier variant."""
    keys = [str(v["key"]) for v in variants]
    children: dict[str, list[int]] = {key: [] for key in keys}
    roots = []
    for index, variant in enumerate(variants):
        parent = variant.get("init_from")
        if not parent:
            roots.append(index)
        elif str(parent) in keys[:index]:
            children[str(parent)].append(index)
        else:
            raise ValueError(f"variant {keys[index]}: init_from={parent} must name an earlier variant")
    order: list[int] = []

    def visit(index: int) -> None:
        order.append(index)
        for child in children[keys[index]]:
            visit(child)

    for index in roots:
        visit(index)
    return order


def _paper_numbers(cfg: DictConfig) -> dict[str, dict[str, float]] | None:
    """The config's ``paper.rows``, checked (``None`` without ``paper``)."""
    paper = cfg.get("paper")
    if paper is None:
        return None
    rows = OmegaConf.to_container(paper.rows) if paper.get("rows") is not None else {}
    return check_paper_numbers(rows, [str(v.key) for v in cfg.variants], DEPTH_COLUMNS, where="paper.rows")


def _parent_missing(variant: DictConfig, finished: dict[str, Any]) -> bool:
    return bool(variant.get("init_from")) and finished.get(variant.init_from) is None


def constant_depth_note(constant: Mapping[str, Any], protocol: Mapping[str, Any]) -> str:
    """The note that puts the table in scale: the first run's ``metrics.json`` ``constant_depth_baseline``, and
    which protocol it was scored under where that is not the table's ``protocol`` (recorded since 2026-12-22)."""
    scored = constant.get("protocol")
    under = ""
    if scored and any(scored[k] != protocol.get(k) for k in scored):
        under = (
            f" under the training runs' protocol (crop {scored['crop']}, {scored['min_depth']:g}-"
            f"{scored['max_depth']:g} m), not this table's"
        )
    return (
        f"For scale: the best constant depth ({constant['constant_depth_m']:.1f} m, the split's median) scores "
        f"Abs Rel {constant['abs_rel']:.3f}, RMSE {constant['rmse']:.3f}, δ<1.25 {constant['a1']:.3f}{under}."
    )


def write_ablation_table(
    rows: Sequence[dict[str, Any]], cfg: DictConfig, command: str, wall_time_s: float
) -> list[str]:
    """Write ``<output>.md``, ``.tex`` and ``.json``; returns their paths."""
    md_path, tex_path, json_path = output_paths(cfg.output, ".md", ".tex", ".json")
    protocol = cfg.evaluation
    scale = "median scaling" if protocol.median_scaling else "metric scale from the stereo baseline"
    images = int(rows[0].get("num_images", 0))
    notes = [
        f"Eigen metrics on the {cfg.data} test split ({images} images), crop {protocol.crop}, depth capped at "
        f"{protocol.max_depth:g} m, {scale}{', flip post-processing' if protocol.post_process else ''}. "
        "Train: S = stereo self-supervision.",
    ]
    constant = rows[0].get("constant_depth_baseline")
    if constant:
        notes.append(constant_depth_note(constant, protocol))
    if len(rows[0].get("seeds") or []) > 1:  # one seed has no spread
        notes.append(
            f"Mean ± standard deviation over seeds {', '.join(str(s) for s in rows[0]['seeds'])}; bold only where a "
            "mean beats every other row's by more than the two spreads together."
        )
    notes += training_notes(rows)
    notes.append(f"Made by `{command}` in {wall_time_s / 60:.1f} min in all (reused runs count nothing).")
    text = markdown_table(ABLATION_COLUMNS, rows) + "\n" + "\n\n".join(notes) + "\n"
    paper = _paper_numbers(cfg)
    if paper:
        source = str(cfg.paper.source)
        text += (
            "\n## Against the paper\n\n"
            "Measured on another dataset, the numbers do not compare in absolute terms; the paper's orderings do.\n\n"
            + comparison_markdown(paper, rows, DEPTH_COLUMNS, source)
        )
    md_path.write_text(text)
    caption = (
        f"Ablation on the {cfg.data} test split, {protocol.crop} crop, cap {protocol.max_depth:g} m. "
        "Lower is better for Abs Rel, Sq Rel, RMSE, RMSE log; higher for the delta columns."
    )
    tex_path.write_text(latex_table(ABLATION_COLUMNS, rows, caption=caption, label="table:ablation"))
    record = {
        "rows": list(rows),
        "protocol": OmegaConf.to_container(protocol),
        "command": command,
        "wall_time_s": round(wall_time_s, 1),
    }
    if paper:
        record["paper_comparison"] = {
            "source": str(cfg.paper.source),
            "rows": paper,
            "orderings": [asdict(o) for o in compare_orderings(paper, rows, DEPTH_COLUMNS)],
        }
    json_path.write_text(json.dumps(record, indent=2) + "\n")
    written = [str(md_path), str(tex_path), str(json_path)]
    curve_runs = [
        {"method": row["method"], **member}
        for row in rows
        for member in row.get("runs") or [row]
        if member.get("run_dir")
    ]
    (curves_path,) = output_paths(cfg.output, "_curves.png")
    if plot_learning_curves(curve_runs, curves_path, title=f"Validation Abs Rel during training ({cfg.data})"):
        written.append(str(curves_path))
    return written


def _machine(run: dict[str, Any]) -> str:
    host = run.get("host")
    where = f"{host['cpu']}, {host['cores']} cores" if host else "machine not recorded"
    if host and host.get("cuda"):
        where = f"{host['cuda']} ({where})"
    what = f"{where}, precision {run.get('precision') or 'not recorded'}"
    # Runs recorded before metrics.json named their code and date say nothing of them (the published records).
    commit = (run.get("code") or {}).get("commit")
    if commit:
        what += f", code {commit}"
    if run.get("finished_at"):
        what += f", finished {str(run['finished_at'])[:10]}"
    return what


def training_notes(rows: Sequence[dict[str, Any]]) -> list[str]:
    """One line per seed (per machine within a seed): each row's steps and wall time, and where they trained. The
    runs of one table may come from several machines (a seed added later, from restored records)."""
    by_seed: dict[Any, list[tuple[str, dict[str, Any]]]] = {}
    for row in rows:
        for member in row.get("runs") or [row]:
            by_seed.setdefault(member.get("seed"), []).append((row["method"], {**row, **member}))
    notes = []
    for seed, members in by_seed.items():
        machines: dict[str, list[str]] = {}
        for method, run in members:
            machines.setdefault(_machine(run), []).append(
                f"{method} {run['global_step']} steps in {run['wall_time_s'] / 60:.1f} min"
            )
        which = "" if seed is None else f", seed {seed}"
        notes += [f"Training{which} ({machine}): {', '.join(runs)}." for machine, runs in machines.items()]
    return notes


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``experiments/ablation_table.py``; returns the exit status."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--resolution", help="resolution config group (conf/resolution), e.g. 256x96 or 1024x384")
    parser.add_argument(
        "--seeds", nargs="+", type=int, help="train every variant once per seed and report mean ± std (e.g. 0 1 2)"
    )
    keys = ("data", "resolution", "trainer", "schedule", "runs_dir", "output", "seeds")
    return run_driver(
        "ablation",
        "ablation_table",
        parser,
        keys,
        ablation_runs,
        write_ablation_table,
        lambda rows: markdown_table(ABLATION_COLUMNS, rows),
        argv,
    )
