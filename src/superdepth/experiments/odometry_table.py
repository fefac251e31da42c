"""``make odometry-table``: the paper's Table 2, long-term trajectory errors of the pose stage.

1. the stereo model (``stereo_experiment``, the sub-pixel model), trained or reused: with the same settings it
   is the ablation table's Ours-SP run;
2. the pose stage (``pose_experiment``) initialised from its best checkpoint, on odometry sequences;
3. ``superdepth-eval task=odometry`` of the pose stage's best checkpoint: per sequence t_rel / r_rel (KITTI
   devkit) and ATE, train / test / overall averages, trajectories and top-down plots.

Writes ``<output>.md`` / ``.tex`` (a row per sequence, then the averages), ``.json`` and
``<output>_<seq>.png`` (the plots).

    python experiments/odometry_table.py [--data D] [--stereo-data D] [--resolution R] [KEY=VALUE ...]
        [pose.KEY=VALUE ...]   (overrides of the pose stage only, e.g. pose.trainer.max_epochs=80)
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
from pathlib import Path
from typing import Any, Sequence

from omegaconf import DictConfig, OmegaConf

from superdepth.experiments.cli import group_overrides, merge_overrides, output_paths, run_driver, schedule_overrides
from superdepth.experiments.runs import evaluate_run, portable_path, run_dir_for, train_or_reuse
from superdepth.experiments.tables import Column, latex_table, markdown_table

__all__ = ["ODOMETRY_COLUMNS", "main", "odometry_rows", "odometry_runs"]

log = logging.getLogger(__name__)

# One method per table, so nothing is ranked (the paper bolds the best of several methods).
ODOMETRY_COLUMNS = (
    Column("sequence", "Seq"),
    Column("role", "Split"),
    Column("length_m", "Length (m)", fmt="{:.0f}"),
    Column("t_rel", "t_rel (%)", r"t$_{rel}$ (\%)", fmt="{:.2f}"),
    Column("r_rel", "r_rel (°/100 m)", r"r$_{rel}$ ($^\circ$/100m)", fmt="{:.2f}"),
    Column("ate", "ATE (m)", fmt="{:.2f}"),
)
AVERAGE_LABELS = (("train", "Train avg"), ("test", "Test avg"), ("overall", "Overall avg"))


def odometry_runs(cfg: DictConfig, extra: Sequence[str], dry_run: bool = False, progress: bool = True) -> dict[str, Any] | None:
    """Train or reuse the stereo and pose runs, evaluate the pose run; ``None`` in a dry run."""
    runtime = [] if progress else ["progress_bar=false"]
    # pose.KEY=VALUE: for the pose stage only (e.g. pose.trainer.max_epochs=80); the rest go to both stages.
    pose_only = [o.removeprefix("pose.") for o in extra if o.startswith("pose.")]
    extra = [o for o in extra if not o.startswith("pose.")]
    stereo = merge_overrides(
        group_overrides(cfg.stereo_experiment, cfg.stereo_data, cfg.resolution, cfg.trainer),
        schedule_overrides(cfg.schedule, cfg.trainer, "stereo"),
        extra,
    )
    stereo_dir = run_dir_for(cfg.runs_dir, str(cfg.stereo_experiment), stereo)
    log.info("[1/3] stereo model: %s", stereo_dir)
    stereo_metrics = train_or_reuse(stereo_dir, stereo, dry_run=dry_run, runtime=runtime)
    init = portable_path(stereo_metrics["checkpoint"]) if stereo_metrics else f"<best checkpoint of {stereo_dir}>"
    data_overrides = [str(o) for o in (cfg.get("data_overrides") or {}).get(cfg.data, [])]
    pose = merge_overrides(
        group_overrides(cfg.pose_experiment, cfg.data, cfg.resolution, cfg.trainer),
        [f"init_from={init}"],
        data_overrides,
        schedule_overrides(cfg.schedule, cfg.trainer, "pose"),
        extra,
        pose_only,
    )
    if dry_run and stereo_metrics is None:
        log.info("[2/3] pose stage (after the stereo run)")
        print(" ".join(["python -m superdepth.train", *pose]))
        return None
    pose_dir = run_dir_for(cfg.runs_dir, str(cfg.pose_experiment), pose)
    log.info("[2/3] pose stage: %s", pose_dir)
    pose_metrics = train_or_reuse(pose_dir, pose, dry_run=dry_run, runtime=runtime)
    if dry_run:
        return None
    log.info("[3/3] odometry evaluation of %s", pose_metrics["checkpoint"])
    evaluation = evaluate_run(pose_dir, pose_metrics["checkpoint"], OmegaConf.to_container(cfg.evaluation), progress,
                              task="odometry")  # conf/eval.yaml's plots: true writes the plots copied below
    return {"stereo_run": str(stereo_dir), "pose_run": str(pose_dir), "stereo": stereo_metrics, "pose": pose_metrics,
            "evaluation": evaluation}


def odometry_rows(evaluation: dict[str, Any]) -> list[dict[str, Any]]:
    """Table 2 rows: the train sequences, the test sequences, then the three averages."""
    sequences = evaluation["sequences"]
    order = sorted(sequences, key=lambda s: ({"train": 0, "test": 1}.get(sequences[s]["role"], 2), s))
    rows = [{"sequence": s, **{k: sequences[s][k] for k in ("role", "length_m", "t_rel", "r_rel", "ate")}} for s in order]
    for key, label in AVERAGE_LABELS:
        average = evaluation["averages"][key]
        if average["sequences"]:
            rows.append({"sequence": label, "role": "", "length_m": None, "t_rel": average["t_rel"],
                         "r_rel": average["r_rel"], "ate": average["ate"]})
    return rows


def write_odometry_table(result: dict[str, Any], cfg: DictConfig, command: str, wall_time_s: float) -> list[str]:
    """Write ``<output>.md``, ``.tex``, ``.json`` and the plots; returns their paths."""
    md_path, tex_path, json_path = output_paths(cfg.output, ".md", ".tex", ".json")
    evaluation = result["evaluation"]
    rows = odometry_rows(evaluation)
    written = [str(md_path), str(tex_path), str(json_path)]
    plots = Path(result["pose_run"]) / "eval_odometry" / "plots"
    for plot in sorted(plots.glob("*.png")):
        target = md_path.with_name(f"{md_path.stem}_{plot.stem}.png")
        shutil.copyfile(plot, target)
        written.append(str(target))
    protocol = evaluation["protocol"]
    pose = result["pose"]
    notes = [
        f"Pose stage ({cfg.pose_experiment}, {pose['config']['resolution']}) on {cfg.data}, initialised from "
        f"{cfg.stereo_experiment}; t_rel / r_rel: KITTI devkit over segments of "
        f"{', '.join(f'{v:g}' for v in protocol['segment_lengths'])} m that fit in each sequence, no scale "
        f"alignment (the stereo stage makes the pose metric); ATE: RMSE of positions, alignment {protocol['align']}. "
        "A trajectory that stands still scores t_rel 100 %.",
        f"Training: stereo {result['stereo']['global_step']} steps in {result['stereo']['wall_time_s'] / 60:.1f} min, "
        f"pose {pose['global_step']} steps in {pose['wall_time_s'] / 60:.1f} min. Made by `{command}` in "
        f"{wall_time_s / 60:.1f} min in all.",
    ]
    md_path.write_text(markdown_table(ODOMETRY_COLUMNS, rows) + "\n" + "\n\n".join(notes) + "\n")
    caption = f"Trajectory errors of the pose stage on {cfg.data} (KITTI devkit t_rel, r_rel; ATE in metres)."
    tex_path.write_text(latex_table(ODOMETRY_COLUMNS, rows, caption=caption, label="table:trajectory-accuracy"))
    json_path.write_text(json.dumps({**result, "rows": rows, "command": command, "wall_time_s": round(wall_time_s, 1)},
                                    indent=2) + "\n")
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``experiments/odometry_table.py``; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stereo-data", help="data group of the stereo stage (default synthetic; kitti_eigen)")
    parser.add_argument("--resolution", help="resolution group of both stages, e.g. 256x96 or 1024x384")
    keys = ("data", "stereo_data", "resolution", "trainer", "schedule", "runs_dir", "output")
    return run_driver("odometry", "odometry_table", parser, keys, odometry_runs, write_odometry_table,
                      lambda result: markdown_table(ODOMETRY_COLUMNS, odometry_rows(result["evaluation"])), argv)
