"""Run records: a finished table run's small files, saved beside a published table and restored without its
checkpoints; every record is checked as data before anything is copied."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from superdepth.host import cpu_model
from superdepth.tables.learning_curves import read_scalar
from superdepth.tables.run_records import (
    SCALARS_FILE,
    records_dir_for,
    restore_run_records,
    save_run_record,
)
from superdepth.tables.runs import RUN_SPEC_FILE, RunFailedError, portable_path, run_dir_for, train_or_reuse

OVERRIDES = ["experiment=paper_baseline", "seed=1"]


def _finished_run(runs: Path, overrides=OVERRIDES) -> Path:
    """A run folder as a table run leaves it: overrides, metrics naming its checkpoint, an evaluation of that
    checkpoint, TensorBoard scalars and a (large, here tiny) checkpoint."""
    from torch.utils.tensorboard import SummaryWriter

    run_dir = run_dir_for(runs, "paper_baseline", overrides)
    (run_dir / "checkpoints").mkdir(parents=True)
    checkpoint = (run_dir / "checkpoints" / "best.ckpt").resolve()
    checkpoint.write_bytes(b"weights")
    (run_dir / RUN_SPEC_FILE).write_text(json.dumps({"overrides": overrides}))
    metrics = {"test": {"abs_rel": 0.2}, "checkpoint": str(checkpoint), "global_step": 20, "wall_time_s": 61.5}
    (run_dir / "metrics.json").write_text(json.dumps(metrics))
    (run_dir / "eval").mkdir()
    evaluation = {"source": str(checkpoint), "protocol": {"crop": "garg"}, "metrics": {"abs_rel": 0.21}}
    (run_dir / "eval" / "depth_metrics.json").write_text(json.dumps(evaluation))
    writer = SummaryWriter(str(run_dir / "tensorboard"))
    for step, value in ((10, 0.5), (20, 0.25)):
        writer.add_scalar("val/abs_rel", value, step)
    writer.add_scalar("train/loss", 0.5, 20)
    writer.add_scalar("train/loss", float("nan"), 30)  # a diverged step: JSON's null in the record
    writer.close()
    return run_dir


def test_a_restored_run_is_reused_as_recorded_with_its_checkpoint_paths_moved_into_the_new_runs_folder(
    tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    run_dir = _finished_run(tmp_path / "here")
    record = save_run_record(run_dir, tmp_path / "records")
    assert record == tmp_path / "records" / run_dir.name
    assert not (record / "checkpoints").exists() and not (record / "tensorboard").exists()
    assert json.loads((record / SCALARS_FILE).read_text())["val/abs_rel"][1][:2] == [20, 0.25]

    restored = restore_run_records(tmp_path / "records", Path("there"))
    assert restored == [Path("there") / run_dir.name]
    metrics = json.loads((restored[0] / "metrics.json").read_text())
    moved = portable_path(Path("there") / run_dir.name / "checkpoints" / "best.ckpt")
    assert metrics["checkpoint"] == moved == f"there/{run_dir.name}/checkpoints/best.ckpt"
    assert json.loads((restored[0] / "eval" / "depth_metrics.json").read_text())["source"] == moved
    assert read_scalar(restored[0]) == read_scalar(run_dir) == [(10, 0.5), (20, 0.25)]
    assert read_scalar(restored[0], "train/loss") == [(20, 0.5)] and len(read_scalar(run_dir, "train/loss")) == 2
    wall_times = [p[2] for p in read_scalar(run_dir, wall_times=True)]
    assert [p[2] for p in read_scalar(restored[0], wall_times=True)] == wall_times
    monkeypatch.setattr(subprocess, "run", lambda command, **kw: pytest.fail(f"trained: {command}"))
    assert train_or_reuse(restored[0], OVERRIDES)["global_step"] == 20


def test_an_existing_run_folder_is_kept_and_no_records_dir_writes_nothing(tmp_path):
    run_dir = _finished_run(tmp_path / "runs")
    assert save_run_record(run_dir, None) is None
    save_run_record(run_dir, tmp_path / "records")
    before = (run_dir / "metrics.json").read_bytes()
    assert restore_run_records(tmp_path / "records", tmp_path / "runs") == []
    assert (run_dir / "metrics.json").read_bytes() == before and (run_dir / "checkpoints" / "best.ckpt").is_file()
    assert records_dir_for("results/ablation") == Path("results/ablation_runs")


def _record(tmp_path: Path) -> Path:
    return save_run_record(_finished_run(tmp_path / "runs"), tmp_path / "records")


@pytest.mark.parametrize(
    "tamper, message",
    [
        (lambda r: (r / RUN_SPEC_FILE).write_text(json.dumps({"overrides": ["seed=2"]})), r"hash to \w+, not to"),
        (
            lambda r: (r / "metrics.json").write_text('{"checkpoint": "x", "global_step": NaN, "wall_time_s": 1}'),
            "non-finite",
        ),  # fmt: skip
        (
            lambda r: (r / "metrics.json").write_text('{"checkpoint": "x", "global_step": -1, "wall_time_s": 1}'),
            "'global_step' must be a number >= 0",
        ),  # fmt: skip
        (lambda r: (r / "metrics.json").write_text("{not json"), "metrics.json: not valid JSON"),
        (lambda r: (r / "metrics.json").unlink(), "no metrics.json"),
        (lambda r: r.rename(r.with_name("paper_baseline-0123ABCD")), "not a run record"),
        (lambda r: r.rename(r.with_name("no-hash")), "not a run record"),
    ],
)
def test_a_bad_record_is_refused_by_name_and_nothing_is_restored(tmp_path, tamper, message):
    record = _record(tmp_path)
    good = save_run_record(_finished_run(tmp_path / "runs2", ["experiment=paper_baseline", "seed=3"]), record.parent)
    tamper(record)
    with pytest.raises(RunFailedError, match=message):
        restore_run_records(tmp_path / "records", tmp_path / "fresh")
    assert not (tmp_path / "fresh" / good.name).exists()  # checked all before copying any


def test_a_record_file_that_is_a_link_is_refused(tmp_path):
    record = _record(tmp_path)
    outside = tmp_path / "outside.json"
    outside.write_text((record / "metrics.json").read_text())
    (record / "metrics.json").unlink()
    os.symlink(outside, record / "metrics.json")
    with pytest.raises(RunFailedError, match="not a regular file"):
        restore_run_records(tmp_path / "records", tmp_path / "fresh")
    with pytest.raises(RunFailedError, match="no such folder of run records"):
        restore_run_records(tmp_path / "nowhere", tmp_path / "fresh")


def test_a_fine_tune_whose_base_checkpoint_is_missing_stops_before_training(tmp_path, monkeypatch):
    monkeypatch.setattr(subprocess, "run", lambda command, **kw: pytest.fail(f"trained: {command}"))
    missing = tmp_path / "runs" / "paper_baseline-0123abcd" / "checkpoints" / "best.ckpt"
    with pytest.raises(RunFailedError, match=r"init_from=.*best.ckpt, which does not exist.*restored from a record"):
        train_or_reuse(tmp_path / "fa", ["experiment=paper_fa", f"init_from={missing}"])
    assert not (tmp_path / "fa").exists()


def test_cpu_model_reads_the_model_name_and_falls_back_without_proc(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: Example CPU 9000 @ 3.0GHz\nflags\t\t: fpu\n")
    assert cpu_model(cpuinfo) == "Example CPU 9000 @ 3.0GHz"
    assert cpu_model(tmp_path / "missing") != ""
