"""The table drivers: table formatting, override merging, train-or-reuse, and a whole tiny ablation and sweep.

The end-to-end part runs the real drivers (training subprocesses) on a 160x48 world at 128x64 with one
training step per run: the numbers are meaningless, the files, rows, reuse and bold marks are not.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

from superdepth.tables import ablation, odometry_table, resolution_sweep
from superdepth.tables import driver as driver_module
from superdepth.tables.driver import merge_overrides, override_key, schedule_overrides
from superdepth.tables.formatting import Column, best_rows, latex_table, markdown_table
from superdepth.tables.runs import RunFailedError, portable_path, run_dir_for, run_key, train_or_reuse

from helpers import REPO_ROOT
from helpers.runs import tiny_world_overrides

COLUMNS = (Column("name", "Name"), Column("err", "Err", better="lower"), Column("acc", "Acc", better="higher"))


# Tables.
def test_best_value_of_each_ranked_column_is_bold_in_markdown_and_latex():
    rows = [{"name": "a", "err": 0.2, "acc": 0.9}, {"name": "b", "err": 0.1, "acc": 0.8}]
    assert best_rows(COLUMNS, rows) == {"err": {1}, "acc": {0}}
    md = markdown_table(COLUMNS, rows).splitlines()
    assert md[2] == "| a | 0.200 | **0.900** |" and md[3] == "| b | **0.100** | 0.800 |"
    tex = latex_table(COLUMNS, rows)
    assert r"a & 0.200 & \textbf{0.900} \\" in tex and r"b & \textbf{0.100} & 0.800 \\" in tex


def test_values_that_print_the_same_are_both_best():
    rows = [{"name": "a", "err": 0.1234, "acc": 0.5}, {"name": "b", "err": 0.1231, "acc": 0.5}]
    assert best_rows(COLUMNS, rows) == {"err": {0, 1}, "acc": {0, 1}}


def test_missing_values_print_a_dash_and_are_never_best():
    rows = [{"name": "a", "err": None, "acc": 0.5}, {"name": "b", "err": 0.3, "acc": float("nan")}]
    assert best_rows(COLUMNS, rows) == {"err": {1}, "acc": {0}}
    assert "| a | - | **0.500** |" in markdown_table(COLUMNS, rows)


def test_a_row_without_a_column_names_the_row_and_the_key():
    with pytest.raises(KeyError, match=r"row 1 .*\['acc'\]"):
        markdown_table(COLUMNS, [{"name": "a", "err": 1, "acc": 1}, {"name": "b", "err": 1}])


def test_latex_escapes_labels():
    tex = latex_table(COLUMNS, [{"name": "SP_FA & 50%", "err": 1.0, "acc": 1.0}])
    assert r"SP\_FA \& 50\%" in tex


# Overrides and run identity.
def test_a_later_override_of_the_same_key_replaces_the_earlier_in_place():
    merged = merge_overrides(["experiment=x", "resolution=256x96", "trainer.max_steps=-1"], ["resolution=128x64"])
    assert merged == ["experiment=x", "resolution=128x64", "trainer.max_steps=-1"]
    assert override_key("+model.extra=1") == "model.extra" and override_key("~data.gt") == "data.gt"
    with pytest.raises(ValueError, match="not KEY=VALUE"):
        merge_overrides(["resolution"])


def test_paths_below_the_working_directory_are_made_relative(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert portable_path(tmp_path / "runs" / "a.ckpt") == "runs/a.ckpt"
    assert portable_path("/elsewhere/a.ckpt") == "/elsewhere/a.ckpt"


def test_run_identity_ignores_the_order_of_overrides_but_not_their_values():
    assert run_key(["a=1", "b=2"]) == run_key(["b=2", "a=1"])
    assert run_key(["a=1", "b=2"]) != run_key(["a=1", "b=3"])
    assert run_dir_for("runs", "paper_sp", ["a=1"]).name == f"paper_sp-{run_key(['a=1'])}"


def test_auto_schedule_is_the_cpu_one_only_on_the_cpu_trainer():
    assert schedule_overrides("auto", "cpu", "stereo") == schedule_overrides("cpu", "gpu", "stereo")
    assert "trainer.max_epochs=24" in schedule_overrides("auto", "cpu", "stereo")
    assert schedule_overrides("auto", "ddp_8xv100", "stereo") == []
    with pytest.raises(ValueError, match="no stage 'warmup'"):
        schedule_overrides("cpu", "cpu", "warmup")


def test_sweep_resolutions_are_parsed_sorted_and_checked():
    assert resolution_sweep.parse_resolutions("384x128, 192x64 256x96") == ["192x64", "256x96", "384x128"]
    with pytest.raises(ValueError, match="'256' is not WIDTHxHEIGHT"):
        resolution_sweep.parse_resolutions("256 x96")
    with pytest.raises(ValueError, match="twice"):
        resolution_sweep.parse_resolutions("256x96 256x96")


def test_relative_change_is_percent_against_the_first_row():
    rows = [{"m": 0.2}, {"m": 0.15}, {"m": 0.3}]
    assert [r["m"] for r in resolution_sweep.relative_change(rows, keys=("m",))] == pytest.approx([0.0, -25.0, 50.0])


# Train-or-reuse without training (the subprocess is replaced by a recorder).
class FakeTraining:
    def __init__(self, returncode: int = 0):
        self.commands: list[list[str]] = []
        self.returncode = returncode

    def __call__(self, command, env=None, check=False):
        self.commands.append(list(command))
        run_dir = Path(next(c for c in command if c.startswith("hydra.run.dir=")).split("=", 1)[1])
        if self.returncode == 0:
            (run_dir / "metrics.json").write_text(json.dumps({"checkpoint": "x.ckpt"}))
        return subprocess.CompletedProcess(command, self.returncode)


def test_a_finished_run_is_reused_and_an_unfinished_one_resumed(tmp_path, monkeypatch):
    fake = FakeTraining()
    monkeypatch.setattr(subprocess, "run", fake)
    run_dir = tmp_path / "run"
    assert train_or_reuse(run_dir, ["seed=1"], runtime=["progress_bar=false"]) == {"checkpoint": "x.ckpt"}
    assert "ckpt_path=last" not in fake.commands[0] and "progress_bar=false" in fake.commands[0]
    assert train_or_reuse(run_dir, ["seed=1"]) == {"checkpoint": "x.ckpt"}
    assert len(fake.commands) == 1  # reused, not retrained
    (run_dir / "metrics.json").unlink()
    (run_dir / "checkpoints").mkdir()
    (run_dir / "checkpoints" / "last.ckpt").write_bytes(b"")
    train_or_reuse(run_dir, ["seed=1"])
    assert fake.commands[-1][-1] == "ckpt_path=last"


def test_a_folder_of_another_run_or_a_failed_training_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(subprocess, "run", FakeTraining())
    train_or_reuse(tmp_path / "run", ["seed=1"])
    with pytest.raises(RunFailedError, match=r"holds a different run"):
        train_or_reuse(tmp_path / "run", ["seed=2"])
    monkeypatch.setattr(subprocess, "run", FakeTraining(returncode=3))
    with pytest.raises(RunFailedError, match=r"exited with status 3 in .*failed.*resume"):
        train_or_reuse(tmp_path / "failed", ["seed=1"])


# The real drivers end to end.
@pytest.fixture(scope="module")
def tiny_run_overrides(tmp_path_factory) -> list[str]:
    root = tmp_path_factory.mktemp("tables")
    return [
        *tiny_world_overrides(root / "world"),
        "resolution=128x64",
        "trainer.max_steps=1",
        "data.batch_size=2",
        "model.depth_net.width_multiplier=0.25",
        "report_baseline=false",
    ]


@pytest.fixture(scope="module")
def tiny_ablation(tmp_path_factory, tiny_run_overrides) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("ablation")
    runs, output = root / "runs", root / "results" / "ablation"
    status = ablation.main(
        ["--seeds", "0", "--runs-dir", str(runs), "--output", str(output), "--no-progress", *tiny_run_overrides]
    )
    assert status == 0
    return runs, output


@pytest.mark.slow
def test_ablation_writes_five_rows_in_the_paper_layout_with_bold_best(tiny_ablation):
    runs, output = tiny_ablation
    md = output.with_suffix(".md").read_text().splitlines()
    assert (
        md[0]
        == "| Method | Resolution | Dataset | Train | Abs Rel | Sq Rel | RMSE | RMSE log | δ<1.25 | δ<1.25² | δ<1.25³ |"
    )
    body = [line for line in md[2:7]]
    labels = ["| Godard + full-res loss", "| Ours", "| Ours-SP", "| Ours-FA", "| Ours-SP+FA"]
    assert [line.split(" | ")[0] for line in body] == labels
    assert all(" | 128x64 | Synth | S | " in line for line in body)
    cells = [line.strip("| ").split(" | ") for line in body]
    assert all(any(row[c].startswith("**") for row in cells) for c in range(4, 11))  # a best in every metric
    record = json.loads(output.with_suffix(".json").read_text())
    rows = record["rows"]
    assert len(rows) == 5 and all(0 < r["abs_rel"] < 10 and 0 <= r["a1"] <= 1 for r in rows)
    # Each ranked column has its bold cell at the row with the best number of the JSON record.
    best_abs_rel = min(round(r["abs_rel"], 3) for r in rows)
    assert f"**{best_abs_rel:.3f}**" in "\n".join(body)
    # The learning curves beside the table: one line per variant, read back from the runs' TensorBoard events.
    curves = json.loads(output.with_name(output.name + "_curves.json").read_text())
    assert output.with_name(output.name + "_curves.png").stat().st_size > 1000
    # (The tiny stereo runs end before their first validation; the fine-tunes validate.)
    assert curves and {c["label"] for c in curves} <= {r["method"] for r in rows}
    assert all(len(c["steps"]) >= 1 and all(0 < v < 10 for v in c["val/abs_rel"]) for c in curves)
    # The fine-tunes start from their base variant's best checkpoint.
    by_key = {r["key"]: r for r in rows}
    assert f"init_from={portable_path(by_key['baseline']['checkpoint'])}" in by_key["fa"]["overrides"]
    assert f"init_from={portable_path(by_key['sp']['checkpoint'])}" in by_key["sp_fa"]["overrides"]
    # The paper's Table 1 beside it: both values per row, and every ordering of the paper (one seed: no spread).
    text = output.with_suffix(".md").read_text()
    assert "## Against the paper" in text and "| Ours-SP, paper | 0.112 |" in text and "| Ours-SP, measured |" in text
    orderings = record["paper_comparison"]["orderings"]
    assert len(orderings) > 20 and all(o["verdict"].endswith("(one seed)") for o in orderings)
    assert {"better": "sp", "worse": "baseline", "column": "abs_rel"}.items() <= next(
        o for o in orderings if {o["better"], o["worse"]} == {"sp", "baseline"} and o["column"] == "abs_rel"
    ).items()
    tex = output.with_suffix(".tex").read_text()
    assert tex.count(r"\\") == 6 and r"\textbf{" in tex and r"$\delta < 1.25^2$" in tex
    assert len(list(runs.iterdir())) == 5
    assert not output.with_name("ablation_runs").exists()  # --output is a draft: no run records


@pytest.mark.slow
def test_a_second_ablation_reuses_every_run(tiny_ablation, tiny_run_overrides, monkeypatch):
    runs, output = tiny_ablation
    before = {p: p.stat().st_mtime_ns for p in runs.glob("*/metrics.json")}
    trained = []
    monkeypatch.setattr(subprocess, "run", lambda command, **kw: trained.append(command))
    assert (
        ablation.main(
            ["--seeds", "0", "--runs-dir", str(runs), "--output", str(output), "--no-progress", *tiny_run_overrides]
        )
        == 0
    )
    assert trained == [] and {p: p.stat().st_mtime_ns for p in runs.glob("*/metrics.json")} == before


@pytest.mark.slow
def test_the_sweep_trains_each_resolution_writes_fig_3_and_reuses_its_runs(tiny_run_overrides, tmp_path, monkeypatch):
    runs, output = tmp_path / "runs", tmp_path / "sweep"
    argv = [
        "--runs-dir",
        str(runs),
        "--output",
        str(output),
        "--experiment",
        "paper_baseline",
        "--seeds",
        "0",
        "--resolutions",
        "128x64 192x64",
        "--no-progress",
        *[o for o in tiny_run_overrides if not o.startswith("resolution=")],
    ]
    assert resolution_sweep.main(argv) == 0
    sweep = json.loads(output.with_suffix(".json").read_text())
    assert [(r["model"], r["resolution"]) for r in sweep["rows"]] == [
        ("paper_baseline", "128x64"),
        ("paper_baseline", "192x64"),
    ]
    assert all(r["seeds"] == [0] and "seed=0" in r["overrides"] for r in sweep["rows"])
    assert sweep["relative_change_percent"]["paper_baseline"][0] == {k: 0.0 for k in resolution_sweep.PLOTTED}
    assert output.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert output.with_suffix(".md").read_text().startswith("### paper_baseline\n\n| Resolution | Abs Rel |")
    assert len(list(runs.iterdir())) == 2
    monkeypatch.setattr(subprocess, "run", lambda command, **kw: pytest.fail(f"trained again: {command}"))
    assert resolution_sweep.main(argv) == 0


@pytest.mark.slow
def test_without_publish_the_tables_go_beside_the_runs_and_results_is_untouched(
    tiny_ablation, tiny_run_overrides, tmp_path, monkeypatch
):
    runs, _ = tiny_ablation
    monkeypatch.chdir(tmp_path)  # the table config's output, results/ablation, is relative to the working folder
    monkeypatch.setattr(subprocess, "run", lambda command, **kw: pytest.fail(f"trained: {command}"))  # all reused
    assert ablation.main(["--seeds", "0", "--runs-dir", str(runs), "--no-progress", *tiny_run_overrides]) == 0
    assert not (tmp_path / "results").exists()
    assert (runs / "ablation.md").is_file() and (runs / "ablation.json").is_file()
    assert (
        ablation.main(["--seeds", "0", "--runs-dir", str(runs), "--no-progress", "--publish", *tiny_run_overrides]) == 0
    )
    published = json.loads((tmp_path / "results" / "ablation.json").read_text())
    assert published["rows"] == json.loads((runs / "ablation.json").read_text())["rows"]
    # Publishing records every run of the table beside it; a draft records none.
    assert sorted(p.name for p in (tmp_path / "results" / "ablation_runs").iterdir()) == sorted(
        p.name for p in runs.iterdir() if p.is_dir()
    )
    assert not (runs / "ablation_runs").exists()


@pytest.mark.slow
def test_a_table_rebuilt_from_its_run_records_alone_trains_nothing_and_says_where_each_seed_trained(
    tiny_ablation, tiny_run_overrides, tmp_path, monkeypatch, caplog
):
    runs, _ = tiny_ablation
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(subprocess, "run", lambda command, **kw: pytest.fail(f"trained: {command}"))
    argv = ["--seeds", "0", "--runs-dir", str(runs), "--no-progress", "--publish", *tiny_run_overrides]
    assert ablation.main(argv) == 0
    first = json.loads((tmp_path / "results" / "ablation.json").read_text())
    curves = (tmp_path / "results" / "ablation_curves.json").read_text()
    # The same table on a machine without the runs: the runs folder (checkpoints and all) is gone.
    kept = runs.with_name(runs.name + "-kept")
    runs.rename(kept)
    try:
        assert ablation.main([*argv, "--restore-runs"]) == 0
        again = json.loads((tmp_path / "results" / "ablation.json").read_text())
        assert not list(runs.glob("*/checkpoints"))  # restored from the records, not copied
        # Another protocol needs the weights, which a record does not keep: one line saying so, no traceback.
        assert ablation.main([*argv, "eval.max_depth=50"]) == 1
        assert "restored from a record without checkpoints" in caplog.text
    finally:
        if runs.exists():
            shutil.rmtree(runs)
        kept.rename(runs)
    for key in ("abs_rel", "rmse", "a1", "global_step", "checkpoint", "overrides", "host", "precision"):
        assert [r[key] for r in again["rows"]] == [r[key] for r in first["rows"]], key
    assert (tmp_path / "results" / "ablation_curves.json").read_text() == curves  # from the records' scalars
    text = (tmp_path / "results" / "ablation.md").read_text()
    row = first["rows"][0]
    where = f"{row['host']['cpu']}, {row['host']['cores']} cores, precision {row['precision']}"
    if row["code"]["commit"]:  # a git checkout: its commit, then the day the run finished
        where += f", code {row['code']['commit']}"
    assert f"Training, seed 0 ({where}, finished {row['finished_at'][:10]}): " in text


@pytest.mark.parametrize(
    "make_arguments, publishes",
    [
        (["ablation-table"], True),
        (["ablation-table", "SEEDS=0 1", "RESTORE=1"], True),  # a seed added to the published table's records
        (["odometry-table"], True),
        (["ablation-table", "ARGS=trainer.max_steps=5 resolution=128x64"], False),  # the documented smoke run
        (["resolution-sweep", "ARGS=trainer.max_steps=5"], False),
        (["odometry-table", "ARGS=trainer.max_steps=5", "PUBLISH=--publish"], True),
        (["bench"], True),
        (["bench", "ARGS=--steps 1 --resolutions 128x64"], False),
        # Another setting without ARGS is not the published one either.
        (["ablation-table", "RES=128x64"], False),
        (["ablation-table", "TRAINER=gpu"], False),
        (["ablation-table", "DATA=kitti_eigen"], False),
        (["resolution-sweep", "RESOLUTIONS=128x32"], False),
        (["odometry-table", "RES=128x64"], False),
        (["odometry-table", "POSE_DATA=kitti_odometry"], False),
    ],
)
def test_the_makefile_publishes_the_default_tables_only(make_arguments, publishes):
    # make -n prints the driver's command line without running it.
    printed = subprocess.run(
        ["make", "-n", "-C", str(REPO_ROOT), *make_arguments], capture_output=True, text=True, check=True
    ).stdout
    driver = [line for line in printed.splitlines() if "experiments/" in line or "superdepth.bench" in line]
    assert len(driver) == 1 and ("--publish" in driver[0].split()) == publishes, printed
    assert ("--restore-runs" in driver[0].split()) == ("RESTORE=1" in make_arguments), printed


class _Parsed(Exception):
    """Raised by a stand-in right after a driver has parsed its command line."""


@pytest.mark.parametrize("table", ["ablation-table", "resolution-sweep", "odometry-table"])
def test_the_makefile_keeps_overrides_out_of_the_seeds_and_records_options(table, monkeypatch):
    # --seeds takes one or more integers and --restore-runs an optional folder: an override after either would be
    # read as its value ("--seeds: invalid int value: 'trainer.max_steps=5'").
    printed = subprocess.run(
        ["make", "-n", "-C", str(REPO_ROOT), table, "SEEDS=0 1", "RESTORE=1", "ARGS=trainer.max_steps=5"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    driver = printed.replace("\\\n", " ")  # make -n keeps a recipe's continued lines
    driver = next(line for line in driver.splitlines() if "experiments/" in line)
    parsed = []

    def stop_after_parsing(table, args, keys):
        parsed.append(args)
        raise _Parsed

    monkeypatch.setattr(driver_module, "load_table_config", stop_after_parsing)
    main = {"ablation-table": ablation, "resolution-sweep": resolution_sweep, "odometry-table": odometry_table}[table]
    with pytest.raises(_Parsed):
        main.main(shlex.split(driver)[2:])
    args = parsed[0]
    assert args.seeds == [0, 1] and args.restore_runs == "" and args.overrides == ["trainer.max_steps=5"]


def test_a_failing_run_stops_the_driver_with_status_1_and_names_the_run(tmp_path, caplog):
    # A KITTI root that does not exist composes, and fails in the training subprocess when the data is read.
    status = resolution_sweep.main(
        [
            "--runs-dir",
            str(tmp_path),
            "--output",
            str(tmp_path / "s"),
            "--resolutions",
            "128x32",
            "--no-progress",
            "data=kitti_eigen",
            f"data.root={tmp_path / 'no_kitti'}",
        ]  # fmt: skip
    )
    assert status == 1
    assert "exited with status 1" in caplog.text and str(tmp_path) in caplog.text
    assert not (tmp_path / "s.md").exists()


@pytest.mark.slow
def test_odometry_table_trains_both_stages_and_writes_table_2(tmp_path, monkeypatch):
    # The stereo stage's world (data=synthetic) and the pose stage's (data=synthetic_eigen, with long drives) go
    # to their default folders under the cache; data.world_root would make them collide. The evaluation
    # (data=synthetic_odometry) must read the pose stage's folder.
    monkeypatch.setenv("SUPERDEPTH_CACHE", str(tmp_path / "cache"))
    tiny = [o for o in tiny_world_overrides(None, drives=10, frames=4)]
    output = tmp_path / "results" / "odometry"
    status = odometry_table.main(
        [
            "--runs-dir",
            str(tmp_path / "runs"),
            "--output",
            str(output),
            "--no-progress",
            *tiny,
            "pose.data.world.odometry_frames=30",
            "resolution=128x64",
            "trainer.max_steps=1",
            "data.batch_size=2",
            "model.depth_net.width_multiplier=0.25",
            "report_baseline=false",
            "eval.segment_lengths=[10,20]",
        ]
    )
    assert status == 0
    md = output.with_suffix(".md").read_text().splitlines()
    assert md[0] == (
        "| Seq | Split | Length (m) | t_rel (%) | r_rel (°/100 m) | ATE (m) | Snippet ATE (m) | Const. vel. t_rel (%) "
        "| Const. vel. r_rel (°/100 m) | Const. vel. ATE (m) | Const. vel. snippet ATE (m) |"
    )
    assert [line.split(" | ")[:2] for line in md[2:9]] == [
        ["| 10", "train"],
        ["| 11", "train"],
        ["| 12", "train"],
        ["| 13", "test"],
        ["| Train avg", ""],
        ["| Test avg", ""],
        ["| Overall avg", ""],
    ]
    record = json.loads(output.with_suffix(".json").read_text())
    # The three data choices of the default protocol, and the roles of the evaluation data.
    assert {
        k: record["protocol"][k] for k in ("stereo_data", "pose_data", "data", "train_sequences", "test_sequences")
    } == {
        "stereo_data": "synthetic",
        "pose_data": "synthetic_eigen",
        "data": "synthetic_odometry",
        "train_sequences": ["10", "11", "12"],
        "test_sequences": ["13"],
    }
    pose_overrides = json.loads((Path(record["pose_run"]) / "table_run.json").read_text())["overrides"]
    stereo_overrides = json.loads((Path(record["stereo_run"]) / "table_run.json").read_text())["overrides"]
    assert "data=synthetic" in stereo_overrides and "data=synthetic_eigen" in pose_overrides
    # The pose stage starts from the stereo run's checkpoint.
    assert f"init_from={portable_path(record['stereo']['checkpoint'])}" in pose_overrides
    # pose.KEY=VALUE reaches the pose stage only, and (a world parameter) the evaluation: both read one world
    # folder, the raw layout for training and the odometry layout for scoring.
    assert "data.world.odometry_frames=30" in pose_overrides and not any(
        "odometry_frames" in o for o in stereo_overrides
    )
    evaluation = record["evaluation"]
    assert (
        evaluation["overrides"][0] == "data=synthetic_odometry"
        and "data.world.odometry_frames=30" in evaluation["overrides"]
    )
    world = Path(evaluation["data"]["root"]).parent
    assert world.name == "160x48_10x4_seed0_odometry-True-4x30" and (world / "raw").is_dir()
    sequences = evaluation["sequences"]
    assert set(sequences) == {"10", "11", "12", "13"} and all(s["frames"] == 30 for s in sequences.values())
    assert all(s["t_rel"] > 0 and s["ate"] > 0 for s in sequences.values())
    assert record["rows"][6]["t_rel"] == pytest.approx(sum(sequences[n]["t_rel"] for n in sequences) / 4)
    # The constant-velocity baseline beside the model: the mean motion of train drives 10-12's 3 x 29 steps.
    baseline = evaluation["baselines"]["constant_velocity"]
    assert baseline["motion"]["train_sequences"] == ["10", "11", "12"] and baseline["motion"]["steps"] == 87
    assert [r["cv_t_rel"] for r in record["rows"][:4]] == [baseline["sequences"][n]["t_rel"] for n in sorted(sequences)]
    assert record["rows"][5]["cv_ate"] == baseline["averages"]["test"]["ate"]
    assert record["rows"][5]["cv_snippet_ate"] == baseline["averages"]["test"]["snippet_ate"]
    assert [r["snippet_ate"] for r in record["rows"][:4]] == [sequences[n]["snippet_ate"] for n in sorted(sequences)]
    assert evaluation["protocol"]["snippet_length"] == 5  # conf/tables/odometry.yaml's evaluation block
    notes = output.with_suffix(".md").read_text()
    assert (
        "stereo stage paper_sp on data=synthetic; pose stage paper_pose (128x64) on data=synthetic_eigen" in notes
        and "scored on data=synthetic_odometry: train sequences 10, 11, 12 (Train avg), test sequences 13" in notes
    )
    assert "no scale alignment" in notes and "Constant-velocity baseline (const. vel.)" in notes
    assert "Snippet ATE (SfMLearner's, Zhou et al. CVPR 2017): every window of 5 consecutive frames" in notes
    assert r"CV t$_{rel}$" in output.with_suffix(".tex").read_text()
    trajectory = (Path(record["pose_run"]) / "eval_odometry" / "trajectories" / "13.txt").read_text().splitlines()
    assert len(trajectory) == 30 and all(len(line.split()) == 12 for line in trajectory)
    assert output.with_name("odometry_13.png").read_bytes()[:4] == b"\x89PNG"


def test_odometry_table_dry_run_prints_the_three_commands_and_refuses_mixed_protocols(tmp_path, capsys, caplog):
    assert odometry_table.main(["--runs-dir", str(tmp_path), "--dry-run", "--data", "kitti_odometry"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3
    assert "experiment=paper_sp data=kitti_eigen" in lines[0] and "experiment=paper_pose data=kitti_eigen" in lines[1]
    assert "superdepth.evaluate task=odometry" in lines[2] and lines[2].endswith(" data=kitti_odometry")
    assert not list(tmp_path.iterdir())  # nothing trained
    # The SfMLearner split trains the pose net on 00-08: four of the paper's test sequences.
    status = odometry_table.main(
        [
            "--runs-dir",
            str(tmp_path),
            "--dry-run",
            "--data",
            "kitti_odometry",
            "--pose-data",
            "kitti_odometry_sfmlearner",
        ]
    )
    assert (
        status == 1
        and "train_sequences 00, 03, 04, 05, 07, which are test sequences of data=kitti_odometry" in caplog.text
    )
    # A pose world other than the evaluation's.
    status = odometry_table.main(["--runs-dir", str(tmp_path), "--dry-run", "eval.data.world.seed=4"])
    assert status == 1 and "their world_root patterns must name the same folder" in caplog.text


def test_unknown_evaluation_key_is_refused_with_the_known_keys(tmp_path, caplog):
    status = ablation.main(["--runs-dir", str(tmp_path), "--dry-run", "eval.max_dept=50"])
    assert status == 1 and "eval.max_dept: not a key of the evaluation protocol" in caplog.text


def test_each_fine_tune_trains_right_after_its_base_and_the_table_keeps_the_config_order(tmp_path, capsys):
    # A table stopped half way must not leave a base whose fine-tune still needs its checkpoint (records keep none).
    variants = [
        {"key": "godard"},
        {"key": "baseline"},
        {"key": "sp"},
        {"key": "fa", "init_from": "baseline"},
        {"key": "sp_fa", "init_from": "sp"},
        {"key": "fa_again", "init_from": "fa"},
    ]
    assert ablation.training_order(variants) == [0, 1, 3, 5, 2, 4]
    with pytest.raises(ValueError, match="variant fa: init_from=sp must name an earlier variant"):
        ablation.training_order([{"key": "fa", "init_from": "sp"}, {"key": "sp"}])
    # The real table's dry run: the commands in training order, numbered as they run.
    assert ablation.main(["--runs-dir", str(tmp_path), "--dry-run", "--seeds", "0"]) == 0
    commands = [line for line in capsys.readouterr().out.splitlines() if "superdepth.train" in line]
    experiments = [next(w for w in line.split() if w.startswith("experiment=")) for line in commands]
    assert experiments == [f"experiment=paper_{k}" for k in ("godard_fullres", "baseline", "fa", "sp", "sp_fa")]


def test_a_run_whose_config_is_refused_stops_the_driver_before_anything_trains(tmp_path, caplog, monkeypatch):
    trained = []
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: trained.append(a) or pytest.fail("a run was started"))
    # The paper's 8 GPUs cannot split the FA fine-tunes' total batch of 2: refused before Godard and Ours train.
    status = ablation.main(["--runs-dir", str(tmp_path / "runs"), "--no-progress", "--trainer", "ddp_8xv100"])
    assert status == 2 and not trained and not (tmp_path / "runs").exists()
    assert "paper_fa-" in caplog.text and "data.batch_size=2 is the total training batch" in caplog.text
    caplog.clear()
    # A misspelt key: one line naming the run and the key, no run folder left behind.
    status = resolution_sweep.main(["--runs-dir", str(tmp_path / "runs"), "--no-progress", "trainer.max_step=5"])
    assert status == 2 and not trained and not (tmp_path / "runs").exists()
    assert "Could not override 'trainer.max_step'" in caplog.text
    status = resolution_sweep.main(["--runs-dir", str(tmp_path / "runs"), "--no-progress", "--resolutions", "100x32"])
    assert status == 2 and "Could not find 'resolution/100x32'" in caplog.text


def test_the_odometry_drivers_help_shows_values_it_accepts(tmp_path, capsys):
    with pytest.raises(SystemExit):
        odometry_table.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "e.g. synthetic_odometry or kitti_odometry" in text and "(e.g. eval.snippet_length=3)" in text
    # The examples shown are ones the driver takes (the depth tables' eval.post_process=true is refused here).
    assert odometry_table.main(["--runs-dir", str(tmp_path), "--dry-run", "eval.snippet_length=3"]) == 0
    assert odometry_table.main(["--runs-dir", str(tmp_path), "--dry-run", "eval.post_process=true"]) == 1


def test_the_published_output_spelt_another_way_still_writes_its_run_records(tmp_path, monkeypatch):
    from superdepth.tables.driver import run_driver

    monkeypatch.chdir(tmp_path)
    seen = []

    def write(result, cfg, command, wall_time_s):
        seen.append(cfg.records_dir)
        return []

    def build(cfg, overrides, dry_run, progress):
        return None if dry_run else {"rows": []}

    for output in ("results/ablation", "./results/ablation", str(tmp_path / "results" / "ablation")):
        argv = ["--output", output, "--runs-dir", str(tmp_path / "runs")]
        parser = argparse.ArgumentParser()
        assert run_driver("ablation", "ablation_table", parser, ("output",), build, write, str, argv) == 0
    assert seen == ["results/ablation_runs"] * 3
