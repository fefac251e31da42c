"""The command line shared by the table drivers: table config, data / resolution / trainer choices, the
training schedule, extra Hydra overrides, dry runs."""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from superdepth.config import CONF_DIR
from superdepth.errors import USAGE_EXIT_CODE, SuperDepthError
from superdepth.tables.run_records import records_dir_for, restore_run_records
from superdepth.tables.runs import RunFailedError, override_key

__all__ = [
    "add_common_arguments",
    "apply_eval_overrides",
    "configure_logging",
    "group_overrides",
    "load_table_config",
    "merge_overrides",
    "output_paths",
    "override_key",
    "run_driver",
    "schedule_overrides",
]

log = logging.getLogger(__name__)

TABLES_DIR = CONF_DIR / "tables"


def add_common_arguments(
    parser: argparse.ArgumentParser,
    data_examples: str = "synthetic or kitti_eigen",
    eval_example: str = "eval.post_process=true",
) -> None:
    """Flags every driver takes; each replaces the key of the same name in its ``conf/tables/*.yaml``.
    ``data_examples`` / ``eval_example``: what the help shows, values that this driver accepts."""
    parser.add_argument("--data", help=f"data config group (conf/data), e.g. {data_examples}")
    parser.add_argument("--trainer", help="trainer config group (conf/trainer), e.g. cpu, gpu, ddp_8xv100")
    parser.add_argument(
        "--schedule",
        choices=("auto", "cpu", "paper"),
        help="training schedule (conf/tables/schedules.yaml); auto: cpu when --trainer cpu",
    )
    parser.add_argument("--runs-dir", help="where the training runs live (shared between the drivers)")
    parser.add_argument(
        "--output",
        help="output path prefix of the table files (default: <runs-dir>/<table>, or the "
        "table config's output, e.g. results/ablation, with --publish)",
    )
    parser.add_argument(
        "--publish",
        action="store_true",
        help="write the tables to the table config's output (results/...), replacing the published "
        "ones; without it they go beside the runs and results/ is left alone",
    )
    parser.add_argument(
        "--restore-runs",
        nargs="?",
        const="",
        metavar="RECORDS",
        help="before training, restore the runs recorded in RECORDS (default: the published table's records, "
        "e.g. results/ablation_runs) where their run folders are missing; they are reused, the others train",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the training commands, train nothing")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars (logs, CI)")
    parser.add_argument(
        "overrides",
        nargs="*",
        metavar="KEY=VALUE",
        help="Hydra overrides added to every training run (they win over the driver's own); "
        f"eval.KEY=VALUE changes the evaluation protocol instead (e.g. {eval_example})",
    )


def load_table_config(name: str, args: argparse.Namespace, keys: Sequence[str]) -> DictConfig:
    """``conf/tables/<name>.yaml`` with the command-line values of ``keys`` (attribute names of ``args``) merged in."""
    path = TABLES_DIR / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"table config {path} not found")
    cfg = OmegaConf.load(path)
    for key in keys:
        value = getattr(args, key, None)
        if value is not None:
            OmegaConf.update(cfg, key, value, force_add=True)
    return cfg


def group_overrides(experiment: str, data: str, resolution: str, trainer: str) -> list[str]:
    """The config-group choices every driver's run starts from."""
    return [f"experiment={experiment}", f"data={data}", f"resolution={resolution}", f"trainer={trainer}"]


def merge_overrides(*lists: Sequence[str]) -> list[str]:
    """Concatenate override lists; a later override of the same key replaces the earlier one (in its place),
    so that ``ARGS="resolution=128x64"`` replaces the driver's ``resolution=`` instead of Hydra refusing two."""
    merged: dict[str, str] = {}
    for overrides in lists:
        for override in overrides:
            if "=" not in override:
                raise ValueError(f"override {override!r} is not KEY=VALUE")
            merged[override_key(override)] = override
    return list(merged.values())


def apply_eval_overrides(cfg: DictConfig, overrides: Sequence[str]) -> list[str]:
    """Move the ``eval.KEY=VALUE`` overrides into ``cfg.evaluation`` (keys it has only); returns the others."""
    training = [o for o in overrides if not o.startswith("eval.")]
    protocol = [o.removeprefix("eval.") for o in overrides if o.startswith("eval.")]
    if protocol:
        updates = OmegaConf.from_dotlist(protocol)
        unknown = sorted(set(updates) - set(cfg.evaluation))
        if unknown:
            raise ValueError(f"eval.{unknown[0]}: not a key of the evaluation protocol; keys: {sorted(cfg.evaluation)}")
        cfg.evaluation = OmegaConf.merge(cfg.evaluation, updates)
    return training


def schedule_overrides(schedule: str, trainer: str, stage: str) -> list[str]:
    """The overrides of ``stage`` (stereo, finetune, pose) in ``schedule`` (auto, cpu, paper)."""
    schedules = OmegaConf.load(TABLES_DIR / "schedules.yaml")
    name = ("cpu" if trainer == "cpu" else "paper") if schedule == "auto" else schedule
    if name not in schedules:
        raise ValueError(f"schedule {schedule!r}: not in {TABLES_DIR / 'schedules.yaml'} (has {list(schedules)})")
    if stage not in schedules[name]:
        raise ValueError(f"schedule {name!r} has no stage {stage!r} (has {list(schedules[name])})")
    return [str(o) for o in schedules[name][stage]]


def configure_logging() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")


def output_paths(prefix: str | Path, *suffixes: str) -> list[Path]:
    """``prefix`` + each suffix, with the parent folder created."""
    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    return [prefix.with_name(prefix.name + s) for s in suffixes]


def run_driver(
    table: str,
    script: str,
    parser: argparse.ArgumentParser,
    keys: Sequence[str],
    build: Callable[..., Any],
    write: Callable[[Any, DictConfig, str, float], list[str]],
    render: Callable[[Any], str],
    argv: Sequence[str] | None = None,
    help_examples: Mapping[str, str] | None = None,
) -> int:
    """The body of every driver's ``main``: parse, load ``conf/tables/<table>.yaml``, train or reuse and
    evaluate (``build(cfg, overrides, dry_run=, progress=)``), write the files, print the table; exit status.
    ``help_examples``: :func:`add_common_arguments`' examples for this driver."""
    add_common_arguments(parser, **dict(help_examples or {}))
    given = list(argv) if argv is not None else sys.argv[1:]
    args = parser.parse_args(given)
    configure_logging()
    started = time.perf_counter()
    try:
        cfg = load_table_config(table, args, keys)
        # The table config's own output, whatever --output says: the published tables and their run records.
        published = str(OmegaConf.load(TABLES_DIR / f"{table}.yaml").output)
        if args.output is None and not args.publish:
            # A draft (a smoke run, a changed setting) never replaces the published tables of results/.
            cfg.output = str(Path(cfg.runs_dir) / Path(published).name)
        # A published table records each run as it is evaluated; a draft records none.
        # The same folder however it is spelt (./results/ablation): a published table without its records could
        # not be rebuilt on another machine.
        is_published = Path(str(cfg.output)).resolve() == Path(published).resolve()
        cfg.records_dir = str(records_dir_for(published)) if is_published else None
        if args.restore_runs is not None:
            records = args.restore_runs or str(records_dir_for(published))
            restored = restore_run_records(records, cfg.runs_dir)
            log.info("restored %d run(s) from %s into %s", len(restored), records, cfg.runs_dir)
        overrides = apply_eval_overrides(cfg, args.overrides)
        if not args.dry_run:
            # A dry pass first, quiet: it composes and checks every run's config (a misspelt key, a total batch that
            # 8 GPUs do not divide), so such a run is refused before the first of the others trains for hours.
            logging.disable(logging.INFO)
            try:
                with contextlib.redirect_stdout(io.StringIO()):
                    build(cfg, overrides, dry_run=True, progress=False)
            finally:
                logging.disable(logging.NOTSET)
        result = build(cfg, overrides, dry_run=args.dry_run, progress=not args.no_progress)
    except SuperDepthError as error:  # bad input (a key, a file, a checkpoint): one line, the usage status
        log.error("%s: %s", script, error)
        return USAGE_EXIT_CODE
    except (RunFailedError, ValueError, FileNotFoundError) as error:
        log.error("%s: %s", script, error)
        return 1
    if args.dry_run or result is None:
        return 0
    command = " ".join([f"python experiments/{script}.py", *given])
    for path in write(result, cfg, command, time.perf_counter() - started):
        log.info("written: %s", path)
    if args.output is None and not args.publish:
        log.info("not published: %s.* unchanged (--publish writes there)", published)
    print(render(result))
    return 0
