"""Run records: the few small files of a finished table run that its table row needs, kept beside the published
table, so that a table can be rebuilt, or grown by more seeds, on a machine that does not hold the runs.

A run folder (``<runs_dir>/<prefix>-<hash>``, :mod:`superdepth.tables.runs`) holds checkpoints of hundreds of MB;
its row in a table needs only what :data:`RECORD_FILES` lists (a few kB): the overrides that name it, its
``metrics.json``, its evaluation results, its stored config, and the scalars of its TensorBoard events
(``scalars.json``, for the learning curves and time-to-accuracy). A driver that publishes its table writes the
record of every run as soon as the run is evaluated (``<output>_runs/<run name>/``, e.g. ``results/ablation_runs/``),
so a driver stopped half-way keeps the records of the runs it finished.

``--restore-runs`` copies records back into the runs folder, where such a run folder is missing, before the driver
starts: the restored runs are reused as finished runs (their metrics and evaluations as recorded), and only the
missing ones train. A restored run has no checkpoint: a fine-tune whose base run was restored must be restored too
(or the base run retrained), which the ablation driver says before it trains.

A record is data read from disk: its folder name must be a run name, its overrides must hash to that name, its
files must be regular files of bounded size and valid JSON with finite numbers; nothing in it is executed.
"""

from __future__ import annotations

import json
import logging
import math
import re
import shutil
from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any

from superdepth.tables.learning_curves import SCALARS_FILE
from superdepth.tables.runs import RUN_SPEC_FILE, RunFailedError, portable_path, run_key

__all__ = [
    "RECORD_FILES",
    "SCALARS_FILE",
    "records_dir_for",
    "restore_run_records",
    "save_run_record",
]

log = logging.getLogger(__name__)

# What a record keeps of a run folder, relative to it; metrics.json is written last on a restore, so a restore cut
# off half-way leaves an unfinished run (trained again), never a finished one without its evaluation.
RECORD_FILES = (
    RUN_SPEC_FILE,
    ".hydra/config.yaml",
    "eval/depth_metrics.json",
    "eval_odometry/odometry_metrics.json",
    SCALARS_FILE,
    "metrics.json",
)
MAX_RECORD_FILE_BYTES = 8 * 2**20
_RUN_NAME = re.compile(r"^[A-Za-z0-9_.]+-[0-9a-f]{8}$")


def records_dir_for(output: str | Path) -> Path:
    """Where the records of a published table's runs go: ``<output>_runs`` (``results/ablation_runs``)."""
    output = Path(output)
    return output.with_name(output.name + "_runs")


def _tensorboard_scalars(run_dir: Path) -> dict[str, list[list[float]]]:
    """Every scalar tag of ``<run_dir>/tensorboard`` as ``[step, value, wall_time]`` rows, by step."""
    folder = run_dir / "tensorboard"
    if not folder.is_dir():
        return {}
    # TensorBoard's reader imports in ~1 s; only a publishing driver pays it.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    accumulator = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    accumulator.Reload()
    scalars = {}
    for tag in accumulator.Tags().get("scalars", []):
        # Of several events at one step (a resumed run) the last one read is kept, as read_scalar does. A diverged
        # value (NaN, inf) is kept as null, which JSON can hold and a record's finite-number check lets through.
        by_step = {
            int(e.step): [int(e.step), float(e.value) if math.isfinite(e.value) else None, float(e.wall_time)]
            for e in accumulator.Scalars(tag)
        }
        scalars[tag] = [by_step[step] for step in sorted(by_step)]
    return scalars


def save_run_record(run_dir: str | Path, records_dir: str | Path | None) -> Path | None:
    """Copy the record files of the finished run ``run_dir`` to ``<records_dir>/<run name>/``; ``None`` (nothing
    written) when ``records_dir`` is ``None``. Files the run lacks (an evaluation it never had) are left out."""
    if records_dir is None:
        return None
    run_dir = Path(run_dir)
    if not (run_dir / "metrics.json").is_file():
        raise RunFailedError(f"{run_dir}: no metrics.json, not a finished run to record")
    record = Path(records_dir) / run_dir.name
    record.mkdir(parents=True, exist_ok=True)
    scalars = _tensorboard_scalars(run_dir)
    for name in RECORD_FILES:
        target, source = record / name, run_dir / name
        if name == SCALARS_FILE and scalars:  # a restored run has no events: its record keeps the recorded ones
            target.write_text(json.dumps(scalars) + "\n")
        elif name != SCALARS_FILE and source.is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
    return record


def _finite_numbers(value: Any, where: str) -> None:
    """Refuse NaN and infinity anywhere in a parsed JSON value (json reads them from ``NaN`` / ``Infinity``)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise RunFailedError(f"{where}: holds a non-finite number ({value})")
    if isinstance(value, Mapping):
        for key, item in value.items():
            _finite_numbers(item, f"{where}: {key}")
    elif isinstance(value, list):
        for index, item in enumerate(value):
            _finite_numbers(item, f"{where}[{index}]")


def _read_record_file(path: Path) -> bytes:
    if path.is_symlink() or not path.is_file():
        raise RunFailedError(f"{path}: not a regular file; a record holds plain files only")
    size = path.stat().st_size
    if size > MAX_RECORD_FILE_BYTES:
        raise RunFailedError(f"{path}: {size} bytes, more than a record file may hold ({MAX_RECORD_FILE_BYTES})")
    return path.read_bytes()


def _parse_json(path: Path, data: bytes) -> Any:
    try:
        value = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise RunFailedError(f"{path}: not valid JSON ({error})") from error
    _finite_numbers(value, str(path))
    return value


def _check_record(record: Path) -> dict[str, bytes]:
    """The files of ``record``, checked; raises :class:`RunFailedError` naming the file and the fault."""
    if not _RUN_NAME.match(record.name):
        raise RunFailedError(f"{record}: not a run record (a record folder is named <prefix>-<8 hex digits>)")
    files = {}
    for name in RECORD_FILES:
        path = record / name
        if path.exists() or path.is_symlink():
            files[name] = _read_record_file(path)
    for required in (RUN_SPEC_FILE, "metrics.json"):
        if required not in files:
            raise RunFailedError(f"{record}: no {required}; a record needs {RUN_SPEC_FILE} and metrics.json")
    parsed = {name: _parse_json(record / name, data) for name, data in files.items() if name.endswith(".json")}
    overrides = parsed[RUN_SPEC_FILE].get("overrides") if isinstance(parsed[RUN_SPEC_FILE], dict) else None
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise RunFailedError(f"{record / RUN_SPEC_FILE}: 'overrides' must be a list of strings")
    expected = record.name.rsplit("-", 1)[1]
    if run_key(overrides) != expected:
        raise RunFailedError(
            f"{record / RUN_SPEC_FILE}: its overrides hash to {run_key(overrides)}, not to the folder's {expected} "
            "(an edited or misplaced record)"
        )
    metrics = parsed["metrics.json"]
    if not isinstance(metrics, dict) or not isinstance(metrics.get("checkpoint"), str):
        raise RunFailedError(f"{record / 'metrics.json'}: no 'checkpoint' path; not a run's metrics.json")
    for key in ("global_step", "wall_time_s"):
        value = metrics.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise RunFailedError(f"{record / 'metrics.json'}: '{key}' must be a number >= 0, got {value!r}")
    return files


def _relocated(path: str, run_name: str, run_dir: Path) -> str:
    """``path`` inside the run folder where it was recorded, moved to the same place in ``run_dir`` (so that a
    fine-tune's ``init_from=``, and the run folder it names, agree with a run trained here); other paths as they are."""
    parts = PurePath(path).parts
    if run_name not in parts:
        return path
    inside = parts[len(parts) - 1 - parts[::-1].index(run_name) + 1 :]
    return portable_path(run_dir.joinpath(*inside)) if inside else path


def restore_run_records(records_dir: str | Path, runs_dir: str | Path) -> list[Path]:
    """Copy every record of ``records_dir`` into ``runs_dir`` where its run folder is missing; returns the run
    folders restored. A run folder that exists (finished, or unfinished and resumable) is kept as it is.

    All records are checked before any is copied: one bad record restores nothing.
    """
    records_dir, runs_dir = Path(records_dir), Path(runs_dir)
    if not records_dir.is_dir():
        raise RunFailedError(f"--restore-runs {records_dir}: no such folder of run records")
    records = sorted(p for p in records_dir.iterdir() if p.is_dir() or p.is_symlink())
    checked = {record: _check_record(record) for record in records}
    restored = []
    for record, files in checked.items():
        run_dir = runs_dir / record.name
        if run_dir.exists():
            log.info("restore: kept the run folder %s (its record was not copied)", run_dir)
            continue
        for name in RECORD_FILES:
            if name not in files:
                continue
            data = files[name]
            if name.endswith(".json") and name not in (RUN_SPEC_FILE, SCALARS_FILE):
                data = _relocate_checkpoint_in(data, name, record.name, run_dir, files)
            target = run_dir / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        restored.append(run_dir)
        log.info("restored the run %s from %s (no checkpoint)", run_dir, record)
    return restored


def _relocate_checkpoint_in(data: bytes, name: str, run_name: str, run_dir: Path, files: Mapping[str, bytes]) -> bytes:
    """The JSON file ``name`` of a record with ``metrics.json``'s ``checkpoint``, and an evaluation's ``source``
    where it names the same file, relocated into ``run_dir``."""
    recorded = json.loads(files["metrics.json"])["checkpoint"]
    value = json.loads(data)
    field = "checkpoint" if name == "metrics.json" else "source"
    if not isinstance(value, dict) or value.get(field) != recorded:
        return data
    value[field] = _relocated(recorded, run_name, run_dir)
    return (json.dumps(value, indent=2) + "\n").encode()
