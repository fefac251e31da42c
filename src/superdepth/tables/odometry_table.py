"""``make odometry-table``: the paper's Table 2, long-term trajectory errors of the pose stage.

Three stages, each with its own data config (``conf/tables/odometry.yaml``: ``protocols.<data>`` gives the
defaults per evaluation data, ``--stereo-data`` / ``--pose-data`` override them):

1. the stereo model (``stereo_experiment``, the sub-pixel model) on ``stereo_data``, trained or reused: with the
   same settings it is the ablation table's Ours-SP run;
2. the pose stage (``pose_experiment``) on ``pose_data``, initialised from the stereo run's best checkpoint
   (the paper: ``kitti_eigen``, whose train split holds the drives of the train sequences; a raw-layout config);
3. ``superdepth-eval task=odometry`` of the pose stage's best checkpoint on ``data``, the odometry-layout
   evaluation data whose ``train_sequences`` / ``test_sequences`` are Table 2's roles, at the pose run's
   resolution: per sequence t_rel / r_rel (KITTI devkit), ATE and snippet ATE of the model and of the constant-velocity
   baseline, train / test / overall averages, trajectories and top-down plots.

Writes ``<output>.md`` / ``.tex`` (a row per sequence, then the averages), ``.json`` and
``<output>_<seq>.png`` (the plots).

    python experiments/odometry_table.py [--data D] [--stereo-data D] [--pose-data D] [--resolution R]
        [KEY=VALUE ...]        (overrides of both training runs; data.world.* / data.world_root also of the evaluation)
        [pose.KEY=VALUE ...]   (overrides of the pose stage only, e.g. pose.trainer.max_epochs=80)
        [eval.KEY=VALUE ...]   (the evaluation protocol, e.g. eval.align=sim3; eval.data.KEY=VALUE its data)
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import shutil
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from superdepth.config import CONF_DIR
from superdepth.evaluation.odometry_report import constant_velocity_note, snippet_note
from superdepth.evaluation.odometry_scores import ODOMETRY_METRIC_KEYS
from superdepth.tables.driver import (
    group_overrides,
    merge_overrides,
    output_paths,
    override_key,
    run_driver,
    schedule_overrides,
)
from superdepth.tables.formatting import Column, aggregate_seeds, latex_table, markdown_table
from superdepth.tables.runs import (
    check_run_config,
    evaluate_run,
    evaluation_dir,
    evaluation_overrides,
    portable_path,
    run_dir_for,
    train_command,
    train_or_reuse,
)

__all__ = [
    "ODOMETRY_COLUMNS",
    "check_protocol",
    "data_choices",
    "main",
    "odometry_notes",
    "odometry_rows",
    "odometry_runs",
    "world_overrides",
]

log = logging.getLogger(__name__)

# One method per table, so nothing is ranked (the paper bolds the best of several methods); the model's columns
# print mean ± std over seeds, the constant-velocity baseline's (``cv_*``, the same motion for every seed) follow.
ODOMETRY_COLUMNS = (
    Column("sequence", "Seq"),
    Column("role", "Split"),
    Column("length_m", "Length (m)", fmt="{:.0f}"),
    Column("t_rel", "t_rel (%)", r"t$_{rel}$ (\%)", fmt="{:.2f}", spread=True),
    Column("r_rel", "r_rel (°/100 m)", r"r$_{rel}$ ($^\circ$/100m)", fmt="{:.2f}", spread=True),
    Column("ate", "ATE (m)", fmt="{:.2f}", spread=True),
    Column("snippet_ate", "Snippet ATE (m)", fmt="{:.3f}", spread=True),
    Column("cv_t_rel", "Const. vel. t_rel (%)", r"CV t$_{rel}$ (\%)", fmt="{:.2f}"),
    Column("cv_r_rel", "Const. vel. r_rel (°/100 m)", r"CV r$_{rel}$ ($^\circ$/100m)", fmt="{:.2f}"),
    Column("cv_ate", "Const. vel. ATE (m)", "CV ATE (m)", fmt="{:.2f}"),
    Column("cv_snippet_ate", "Const. vel. snippet ATE (m)", "CV snippet ATE (m)", fmt="{:.3f}"),
)
METRICS = ODOMETRY_METRIC_KEYS
AVERAGE_LABELS = (("train", "Train avg"), ("test", "Test avg"), ("overall", "Overall avg"))
# Keys that make the runtime only, never what a world holds (ensure_world ignores them).
WORLD_RUNTIME_KEYS = ("progress", "workers")


def data_choices(cfg: DictConfig) -> tuple[str, str, str]:
    """``(stereo_data, pose_data, data)``: the table config's choices, ``null`` ones from ``protocols.<data>``."""
    data = str(cfg.data)
    protocol = (cfg.get("protocols") or {}).get(data) or {}
    choices = []
    for key in ("stereo_data", "pose_data"):
        value = cfg.get(key) or protocol.get(key)
        if not value:
            raise ValueError(
                f"data={data}: no protocols.{data}.{key} in conf/tables/odometry.yaml (its evaluation data: "
                f"{', '.join(cfg.get('protocols') or {})}); for another odometry-layout data config give "
                f"--{key.replace('_', '-')}"
            )
        choices.append(str(value))
    return choices[0], choices[1], data


def world_overrides(overrides: Sequence[str]) -> list[str]:
    """The overrides of the synthetic world (``data.world.*``, ``data.world_root``) among ``overrides``."""

    def is_world(override: str) -> bool:
        key = override_key(override)
        return key == "data.world_root" or key.startswith("data.world.")

    return [o for o in overrides if is_world(o)]


def _has_world(data: str) -> bool:
    """Whether ``conf/data/<data>.yaml`` is the synthetic world: its ``world`` is set, there or in a data config it
    inherits (its ``defaults`` list); ``False`` if no such file (composing it then names the missing group)."""
    path = CONF_DIR / "data" / f"{data}.yaml"
    if not path.is_file():
        return False
    cfg = OmegaConf.load(path)
    if "world" in cfg:
        return cfg.world is not None
    parents = [str(d) for d in cfg.get("defaults") or [] if isinstance(d, str) and str(d) != "_self_"]
    return any(_has_world(parent) for parent in parents)


def _flat_overrides(prefix: str, values: Mapping[str, Any]) -> list[str]:
    """``{"root": "/x", "world": {"seed": 1}}`` -> ``["data.root=/x", "data.world.seed=1"]`` for ``prefix="data"``."""
    flat = []
    for key, value in values.items():
        if isinstance(value, Mapping):
            flat += _flat_overrides(f"{prefix}.{key}", value)
        elif isinstance(value, (list, bool)) or value is None:
            flat.append(f"{prefix}.{key}={json.dumps(value)}")  # [...], true / false, null
        else:
            flat.append(f"{prefix}.{key}={value}")
    return flat


def _compose_data(config: str, overrides: Sequence[str], what: str) -> DictConfig:
    """The resolved ``data`` node of ``conf/<config>.yaml`` under ``overrides`` (errors name the stage)."""
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            composed = compose(config, overrides=list(overrides))
        return OmegaConf.create(OmegaConf.to_container(composed.data, resolve=True))
    except (HydraException, OmegaConfBaseException) as error:
        raise ValueError(f"{what}: the overrides {list(overrides)} do not compose: {error}") from error


def _sequences(data: DictConfig, key: str) -> set[str]:
    return {f"{int(str(s)):02d}" for s in (data.get(key) or [])}


def check_protocol(pose: DictConfig, evaluation: DictConfig, pose_data: str, data: str) -> None:
    """Refuse a pose stage and evaluation that cannot form Table 2 (resolved ``data`` nodes of both).

    - the evaluation data must be in the odometry layout (its sequences carry the roles);
    - a synthetic world must be the same for both (same folder, same world parameters), or the evaluation would
      score drives the pose stage never saw, or render another world;
    - a pose stage trained on odometry sequences must not train or validate on an evaluation test sequence
      (e.g. pose_data=kitti_odometry_sfmlearner, trained on 00-08, scored with the paper's test 00 03 04 05 07).
    """
    if evaluation.get("layout") != "odometry":
        raise ValueError(
            f"data={data} is the evaluation data and must be in the odometry layout (its train / test "
            f"sequences are Table 2's roles), got layout={evaluation.get('layout')!r}: use "
            "data=kitti_odometry, kitti_odometry_sfmlearner or synthetic_odometry"
        )
    if (pose.get("world") is None) != (evaluation.get("world") is None):
        raise ValueError(
            f"pose_data={pose_data} and data={data}: one is the synthetic world and the other is not; "
            "the pose stage must train on the drives that the evaluation scores"
        )
    if pose.get("world") is not None:
        if str(pose.world_root) != str(evaluation.world_root):
            raise ValueError(
                f"pose_data={pose_data} renders its world into {pose.world_root} but data={data} reads "
                f"{evaluation.world_root}: their world_root patterns must name the same folder"
            )
        differ = sorted(
            k
            for k in set(pose.world) | set(evaluation.world)
            if k not in WORLD_RUNTIME_KEYS and pose.world.get(k) != evaluation.world.get(k)
        )
        if differ:
            raise ValueError(
                f"pose_data={pose_data} and data={data} have different world parameters "
                f"({', '.join(differ)}); give data.world.* overrides in ARGS (both stages) or "
                "pose.data.world.* (they reach the evaluation too), not eval.data.world.*"
            )
    if pose.get("layout") == "odometry":
        test = _sequences(evaluation, "test_sequences")
        for key in ("train_sequences", "val_sequences"):
            shared = sorted(_sequences(pose, key) & test)
            if shared:
                raise ValueError(
                    f"pose_data={pose_data} has {key} {', '.join(shared)}, which are test sequences of "
                    f"data={data}: the two protocols would be mixed; evaluate on the pose data's own "
                    f"protocol (data={pose_data}) or train on another"
                )


def _dry_run_line(module: str, overrides: Sequence[str]) -> None:
    print(shlex.join([sys.executable, "-m", module, *overrides]))


def odometry_runs(
    cfg: DictConfig, extra: Sequence[str], dry_run: bool = False, progress: bool = True
) -> dict[str, Any] | None:
    """Train or reuse the stereo and pose runs, evaluate the pose run on the evaluation data; ``None`` in a dry
    run (which prints every command: training, training, evaluation).

    With ``seeds`` (``--seeds 0 1``) both stages train once per seed (``seed=S``; each pose stage starts from its
    seed's stereo model) and the result's ``rows`` are the means over the seeds with their spread
    (:func:`~superdepth.tables.formatting.aggregate_seeds`); the rest of the result (runs, plots) is the first
    seed's, and ``per_seed`` keeps every seed's runs and rows."""
    seeds = [int(seed) for seed in cfg.get("seeds") or []]
    if not seeds:
        return _odometry_runs_of_seed(cfg, extra, dry_run, progress)
    results = [
        _odometry_runs_of_seed(cfg, merge_overrides(extra, [f"seed={seed}"]), dry_run, progress) for seed in seeds
    ]
    if dry_run:
        return None
    per_seed = [
        {"seed": seed, "stereo_run": r["stereo_run"], "pose_run": r["pose_run"], "rows": odometry_rows(r["evaluation"])}
        for seed, r in zip(seeds, results)
    ]
    runs = [{**row, "seed": entry["seed"]} for entry in per_seed for row in entry["rows"]]
    keys = [*METRICS, *(f"cv_{k}" for k in METRICS)]
    return {**results[0], "seeds": seeds, "per_seed": per_seed, "rows": aggregate_seeds(runs, keys, group="sequence")}


def _odometry_runs_of_seed(
    cfg: DictConfig, extra: Sequence[str], dry_run: bool, progress: bool
) -> dict[str, Any] | None:
    stereo_data, pose_data, data = data_choices(cfg)
    runtime = [] if progress else ["progress_bar=false"]
    # pose.KEY=VALUE: for the pose stage only (e.g. pose.trainer.max_epochs=80); the rest go to both stages.
    pose_only = [o.removeprefix("pose.") for o in extra if o.startswith("pose.")]
    extra = [o for o in extra if not o.startswith("pose.")]
    stereo = merge_overrides(
        group_overrides(cfg.stereo_experiment, stereo_data, cfg.resolution, cfg.trainer),
        schedule_overrides(cfg.schedule, cfg.trainer, "stereo"),
        extra,
    )
    protocol_world = [str(o) for o in ((cfg.get("protocols") or {}).get(data) or {}).get("world_overrides") or []]
    if not _has_world(pose_data):
        protocol_world = []  # check_protocol refuses a synthetic evaluation of a KITTI pose stage
    stereo_dir = run_dir_for(cfg.runs_dir, str(cfg.stereo_experiment), stereo)
    log.info("[1/3] stereo model (data=%s): %s", stereo_data, stereo_dir)
    # The pose stage's overrides without its init_from (known once the stereo run is), for the checks.
    pose_settings = merge_overrides(
        group_overrides(cfg.pose_experiment, pose_data, cfg.resolution, cfg.trainer),
        protocol_world,
        schedule_overrides(cfg.schedule, cfg.trainer, "pose"),
        extra,
        pose_only,
    )
    evaluation = OmegaConf.to_container(cfg.evaluation)
    eval_data = evaluation.pop("data", None) or {}
    # The evaluation reads the world the pose stage was trained on: the same world overrides.
    shared_world = world_overrides(pose_settings) if _has_world(data) else []
    eval_overrides = merge_overrides([f"data={data}"], shared_world, _flat_overrides("data", eval_data))
    check_protocol(
        _compose_data("train", [*pose_settings, "init_from=null"], f"pose stage (pose_data={pose_data})"),
        _compose_data("eval", ["task=odometry", *eval_overrides], f"evaluation (data={data})"),
        pose_data,
        data,
    )
    stereo_metrics = train_or_reuse(stereo_dir, stereo, dry_run=dry_run, runtime=runtime)
    init = portable_path(stereo_metrics["checkpoint"]) if stereo_metrics else f"<best checkpoint of {stereo_dir}>"
    pose = merge_overrides(
        group_overrides(cfg.pose_experiment, pose_data, cfg.resolution, cfg.trainer),
        [f"init_from={init}"],
        pose_settings,
    )
    if dry_run and stereo_metrics is None:
        log.info("[2/3] pose stage (data=%s; its folder is named once the stereo run has its checkpoint)", pose_data)
        pose_dir = Path("<pose run dir>")
        check_run_config(pose_dir, pose)
        print(shlex.join(train_command(pose_dir, pose, runtime=runtime)))
        pose_metrics = None
    else:
        pose_dir = run_dir_for(cfg.runs_dir, str(cfg.pose_experiment), pose)
        log.info("[2/3] pose stage (data=%s): %s", pose_data, pose_dir)
        pose_metrics = train_or_reuse(pose_dir, pose, dry_run=dry_run, runtime=runtime)
    checkpoint = pose_metrics["checkpoint"] if pose_metrics else f"<best checkpoint of {pose_dir}>"
    log.info(
        "[3/3] odometry evaluation (data=%s) of %s into %s", data, checkpoint, evaluation_dir(pose_dir, "odometry")
    )
    if dry_run:
        _dry_run_line(
            "superdepth.evaluate",
            evaluation_overrides(pose_dir, checkpoint, evaluation, progress, "odometry", eval_overrides),
        )
        return None
    # conf/eval.yaml's plots: true writes the plots copied by write_odometry_table.
    scores = evaluate_run(pose_dir, checkpoint, evaluation, progress, task="odometry", overrides=eval_overrides)
    return {
        "stereo_run": str(stereo_dir),
        "pose_run": str(pose_dir),
        "stereo": stereo_metrics,
        "pose": pose_metrics,
        "evaluation": scores,
        "protocol": {
            "stereo_data": stereo_data,
            "pose_data": pose_data,
            "data": data,
            "train_sequences": scores["data"]["train_sequences"],
            "test_sequences": scores["data"]["test_sequences"],
            "evaluation_overrides": eval_overrides,
        },
    }


def odometry_rows(evaluation: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Table 2 rows: the train sequences, the test sequences, then the three averages; ``role`` marks each
    sequence's split, ``cv_t_rel`` / ``cv_r_rel`` / ``cv_ate`` / ``cv_snippet_ate`` the constant-velocity
    baseline's (``None`` where it was skipped)."""
    sequences = evaluation["sequences"]
    baseline = (evaluation.get("baselines") or {}).get("constant_velocity")

    def cv(entry: Mapping[str, Any] | None) -> dict[str, Any]:
        return {f"cv_{k}": (entry[k] if entry is not None else None) for k in METRICS}

    order = sorted(sequences, key=lambda s: ({"train": 0, "test": 1}.get(sequences[s]["role"], 2), s))
    rows = [
        {
            "sequence": s,
            **{k: sequences[s][k] for k in ("role", "length_m", *METRICS)},
            **cv(baseline["sequences"][s] if baseline else None),
        }
        for s in order
    ]
    for key, label in AVERAGE_LABELS:
        average = evaluation["averages"][key]
        if average["sequences"]:
            rows.append(
                {
                    "sequence": label,
                    "role": "",
                    "length_m": None,
                    **{k: average[k] for k in METRICS},
                    **cv(baseline["averages"][key] if baseline else None),
                }
            )
    return rows


def _roles_text(evaluation: Mapping[str, Any], role: str) -> str:
    names = [s for s, e in evaluation["sequences"].items() if e["role"] == role]
    return ", ".join(sorted(names)) or "none"


def odometry_notes(result: Mapping[str, Any], cfg: DictConfig, command: str, wall_time_s: float) -> list[str]:
    """The notes under Table 2: the protocol (the data of each stage, the roles, no scale alignment), the
    constant-velocity baseline, the training time."""
    evaluation, protocol, pose = result["evaluation"], result["protocol"], result["pose"]
    segments = evaluation["protocol"]
    return [
        f"Protocol: stereo stage {cfg.stereo_experiment} on data={protocol['stereo_data']}; pose stage "
        f"{cfg.pose_experiment} ({pose['config']['resolution']}) on data={protocol['pose_data']}, initialised from "
        f"the stereo stage; scored on data={protocol['data']}: train sequences {_roles_text(evaluation, 'train')} "
        f"(Train avg), test sequences {_roles_text(evaluation, 'test')} (Test avg), Overall avg over all of them "
        "(unweighted means over sequences).",
        f"t_rel / r_rel: KITTI devkit over segments of {', '.join(f'{v:g}' for v in segments['segment_lengths'])} m "
        f"that fit in each sequence, no scale alignment (the stereo stage makes the pose metric); ATE: RMSE of "
        f"positions, alignment {segments['align']}. A trajectory that stands still scores t_rel 100 %.",
        snippet_note(evaluation),
        constant_velocity_note(evaluation) + " Const. vel. columns: this baseline, scored the same way.",
        f"Training: stereo {result['stereo']['global_step']} steps in {result['stereo']['wall_time_s'] / 60:.1f} min, "
        f"pose {pose['global_step']} steps in {pose['wall_time_s'] / 60:.1f} min. Made by `{command}` in "
        f"{wall_time_s / 60:.1f} min in all.",
    ]


def write_odometry_table(result: dict[str, Any], cfg: DictConfig, command: str, wall_time_s: float) -> list[str]:
    """Write ``<output>.md``, ``.tex``, ``.json`` and the plots; returns their paths."""
    md_path, tex_path, json_path = output_paths(cfg.output, ".md", ".tex", ".json")
    evaluation = result["evaluation"]
    rows = result.get("rows") or odometry_rows(evaluation)
    written = [str(md_path), str(tex_path), str(json_path)]
    plots = evaluation_dir(result["pose_run"], "odometry") / "plots"
    for plot in sorted(plots.glob("*.png")):
        target = md_path.with_name(f"{md_path.stem}_{plot.stem}.png")
        shutil.copyfile(plot, target)
        written.append(str(target))
    notes = odometry_notes(result, cfg, command, wall_time_s)
    if len(result.get("seeds") or []) > 1:  # one seed has no spread
        notes.insert(
            0,
            f"Mean ± standard deviation over seeds {', '.join(str(s) for s in result['seeds'])} (both stages trained "
            "once per seed; training times and plots: the first seed); bold only where a mean beats every other "
            "row's by more than the two spreads together.",
        )
    md_path.write_text(markdown_table(ODOMETRY_COLUMNS, rows) + "\n" + "\n\n".join(notes) + "\n")
    protocol = result["protocol"]
    caption = (
        f"Trajectory errors of the pose stage (trained on {protocol['pose_data']}) and of the constant-velocity "
        f"baseline (CV) on {protocol['data']} (KITTI devkit t_rel, r_rel; ATE in metres)."
    )
    tex_path.write_text(latex_table(ODOMETRY_COLUMNS, rows, caption=caption, label="table:trajectory-accuracy"))
    json_path.write_text(
        json.dumps(
            {**result, "rows": rows, "notes": notes, "command": command, "wall_time_s": round(wall_time_s, 1)}, indent=2
        )
        + "\n"
    )
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``experiments/odometry_table.py``; returns the exit status."""
    epilog = (
        "--data is the evaluation data, in the odometry layout: synthetic_odometry (default), kitti_odometry\n"
        "(the paper's roles) or kitti_odometry_sfmlearner. pose.KEY=VALUE: the pose stage only (data.world.*\n"
        "ones also the evaluation); eval.data.KEY=VALUE: the evaluation data, e.g. eval.data.root=/data/odometry."
    )
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--stereo-data",
        help="data group of the stereo stage (default: protocols.<data>.stereo_data "
        "of conf/tables/odometry.yaml, e.g. synthetic or kitti_eigen)",
    )
    parser.add_argument(
        "--pose-data",
        help="data group of the pose stage's training (default: protocols.<data>."
        "pose_data, e.g. synthetic_eigen or kitti_eigen)",
    )
    parser.add_argument("--resolution", help="resolution group of both stages, e.g. 256x96 or 1024x384")
    parser.add_argument(
        "--seeds", nargs="+", type=int, help="train both stages once per seed and report mean ± std (e.g. 0 1)"
    )
    keys = ("data", "stereo_data", "pose_data", "resolution", "trainer", "schedule", "runs_dir", "output", "seeds")
    return run_driver(
        "odometry",
        "odometry_table",
        parser,
        keys,
        odometry_runs,
        write_odometry_table,
        lambda result: markdown_table(ODOMETRY_COLUMNS, result.get("rows") or odometry_rows(result["evaluation"])),
        argv,
        # The evaluation data is in the odometry layout, and its protocol is the odometry one.
        help_examples={
            "data_examples": "synthetic_odometry or kitti_odometry",
            "eval_example": "eval.snippet_length=3",
        },
    )
