"""Time to accuracy: the threshold crossing read from TensorBoard events with their wall times (written here with
known wall times), the not-reached and no-events answers, and one real tiny training run through the command."""

from __future__ import annotations

import json

import pytest
from torch.utils.tensorboard import SummaryWriter

from superdepth import time_to_accuracy
from superdepth.tables.learning_curves import read_scalar

from helpers.runs import ONE_STEP, tiny_world_overrides

START = 1_000_000.0  # the events' wall times, seconds since the epoch; far before the writer's own header event


def write_events(run_dir, values, seconds, start=START):
    """A run folder whose TensorBoard events hold ``val/abs_rel`` ``values`` at steps 100, 200, ... written
    ``seconds`` after a first event at ``start``."""
    writer = SummaryWriter(log_dir=str(run_dir / "tensorboard"))
    writer.add_scalar("train/loss", 1.0, 0, walltime=start)
    for index, (value, second) in enumerate(zip(values, seconds)):
        writer.add_scalar("val/abs_rel", value, 100 * (index + 1), walltime=start + second)
    writer.close()
    return run_dir


def test_read_scalar_gives_wall_times_when_asked_and_pairs_otherwise(tmp_path):
    write_events(tmp_path, [0.4, 0.3], [10.0, 20.0])
    assert read_scalar(tmp_path) == [(100, pytest.approx(0.4)), (200, pytest.approx(0.3))]
    triples = read_scalar(tmp_path, wall_times=True)
    assert [(s, w) for s, _, w in triples] == [(100, START + 10.0), (200, START + 20.0)]
    assert read_scalar(tmp_path / "nothing", wall_times=True) == []


def test_the_crossing_is_the_first_validation_at_or_below_the_threshold(tmp_path, capsys):
    write_events(tmp_path, [0.5, 0.31, 0.25, 0.2, 0.3], [60.0, 125.5, 190.0, 250.0, 300.0])
    assert time_to_accuracy.main(["--from-run", str(tmp_path), "--threshold", "0.25"]) == 0
    printed = capsys.readouterr().out
    assert "val/abs_rel <= 0.25 after 190.0 s from the training start (0.2500 at step 300" in printed
    record = json.loads((tmp_path / "time_to_accuracy.json").read_text())
    assert record["training_start"] == START and record["sessions"] == 1
    assert record["seconds_to_threshold"] == 190.0 and record["reached"]["step"] == 300
    assert [p["seconds"] for p in record["points"]] == [60.0, 125.5, 190.0, 250.0, 300.0]
    assert record["best"]["step"] == 400 and record["seconds_from_launch_to_threshold"] is None  # no launch here
    assert (tmp_path / "time_to_accuracy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_crossing_skips_non_finite_values():
    points = [{"step": 2, "value": 0.1}, {"step": 1, "value": float("nan")}, {"step": 3, "value": 0.05}]
    assert time_to_accuracy.crossing(points, 0.2) == {"step": 2, "value": 0.1}
    assert time_to_accuracy.crossing(points, 0.01) is None


def test_a_threshold_never_reached_fails_and_names_the_best_value(tmp_path, capsys):
    write_events(tmp_path, [0.5, 0.32, 0.4], [60.0, 120.0, 180.0])
    out = tmp_path / "out"
    assert time_to_accuracy.main(["--from-run", str(tmp_path), "--threshold", "0.3", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "never reached 0.3 in 3 validation(s) over 180.0 s" in err
    assert "best val/abs_rel 0.3200 at step 200, 120.0 s after the training start" in err
    record = json.loads((out / "time_to_accuracy.json").read_text())
    assert (
        record["reached"] is None
        and record["seconds_to_threshold"] is None
        and record["best"]["value"] == pytest.approx(0.32)
    )


def test_a_run_without_the_events_fails(tmp_path, capsys):
    assert time_to_accuracy.main(["--from-run", str(tmp_path)]) == 1
    assert "no val/abs_rel events" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["logger=csv"], "keep logger=tensorboard"),
        (["resolution"], "is not a Hydra override"),
        (["--from-run", ".", "trainer.max_steps=1"], "no overrides or --run-dir"),
    ],
)
def test_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        time_to_accuracy.main(argv)
    assert exit_info.value.code == 2 and message in capsys.readouterr().err


def test_a_non_empty_run_folder_is_refused(tmp_path, capsys):
    (tmp_path / "old.txt").write_text("x")
    with pytest.raises(SystemExit):
        time_to_accuracy.main(["--run-dir", str(tmp_path)])
    assert "not empty" in capsys.readouterr().err


@pytest.mark.slow
def test_a_tiny_training_run_reports_its_first_validation(tiny_world, tmp_path, capsys):
    # One epoch of the tiny world (one step), validated at its end: the threshold 10 is met by any depth. The
    # data is prepared in this process first (the world exists: checked only), as in a real run.
    one_epoch = [o for o in ONE_STEP if not o.startswith("trainer.max_")] + [
        "trainer.max_steps=-1",
        "trainer.max_epochs=1",
        "trainer.check_val_every_n_epoch=1",
    ]
    run_dir = tmp_path / "run"
    argv = ["--run-dir", str(run_dir), "--threshold", "10", *tiny_world_overrides(tiny_world), *one_epoch]
    assert time_to_accuracy.main(argv) == 0
    record = json.loads((run_dir / "time_to_accuracy.json").read_text())
    assert record["overrides"][0] == "experiment=quick" and record["validations"] == 1
    reached = record["reached"]
    assert reached == record["points"][0] and 0 < reached["seconds"] < record["seconds_from_launch_to_threshold"]
    assert (run_dir / "metrics.json").is_file() and (run_dir / "time_to_accuracy.png").is_file()
    assert "val/abs_rel <= 10 after" in capsys.readouterr().out


def test_the_data_is_prepared_before_the_launch_and_the_launch_trains_the_quick_experiment(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(time_to_accuracy, "_prepare_data", lambda overrides: calls.append(("prepare", overrides)))

    def train(run_dir, overrides):
        calls.append(("train", overrides))
        write_events(run_dir, [0.2], [30.0])
        return 0, START - 5.0

    monkeypatch.setattr(time_to_accuracy, "_train", train)
    assert time_to_accuracy.main(["--run-dir", str(tmp_path / "run"), "trainer.max_steps=10"]) == 0
    quick = ["experiment=quick", "trainer.max_steps=10"]
    assert calls == [("prepare", quick), ("train", quick)]
    record = json.loads((tmp_path / "run" / "time_to_accuracy.json").read_text())
    assert record["seconds_to_threshold"] == 30.0 and record["seconds_from_launch_to_threshold"] == 35.0


@pytest.mark.parametrize("status, expected", [(1, 1), (2, 2), (-9, 1)])
def test_a_failed_training_fails_the_command_and_an_own_experiment_replaces_quick(
    status, expected, tmp_path, monkeypatch
):
    launched = []
    monkeypatch.setattr(time_to_accuracy, "_prepare_data", lambda overrides: None)
    monkeypatch.setattr(
        time_to_accuracy, "_train", lambda run_dir, overrides: launched.append(overrides) or (status, 0.0)
    )
    assert time_to_accuracy.main(["--run-dir", str(tmp_path / "run"), "experiment=paper_sp"]) == expected
    assert launched == [["experiment=paper_sp"]] and not (tmp_path / "run" / "time_to_accuracy.json").exists()
