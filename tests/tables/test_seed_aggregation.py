"""Tables over seeds: means and spreads per cell, bold only where a difference exceeds the spread."""

from __future__ import annotations

import json
import math

import pytest
from omegaconf import OmegaConf

from superdepth.config import CONF_DIR
from superdepth.tables import ablation
from superdepth.tables.formatting import Column, aggregate_seeds, best_rows, latex_table, markdown_table

COLUMNS = (
    Column("method", "Method"),
    Column("abs_rel", "Abs Rel", better="lower"),
    Column("a1", "d1", better="higher"),
)


def _runs() -> list[dict]:
    return [
        {"key": "sp", "method": "SP", "seed": 0, "abs_rel": 0.120, "a1": 0.86},
        {"key": "rc", "method": "RC", "seed": 0, "abs_rel": 0.150, "a1": 0.85},
        {"key": "sp", "method": "SP", "seed": 1, "abs_rel": 0.130, "a1": 0.84},
        {"key": "rc", "method": "RC", "seed": 1, "abs_rel": 0.160, "a1": 0.87},
    ]


def test_aggregate_seeds_gives_the_mean_and_the_sample_spread():
    rows = aggregate_seeds(_runs(), ["abs_rel", "a1"])
    assert [r["method"] for r in rows] == ["SP", "RC"] and rows[0]["seeds"] == [0, 1]
    assert rows[0]["abs_rel"] == pytest.approx(0.125)
    assert rows[0]["abs_rel_std"] == pytest.approx(math.sqrt(2 * 0.005**2))  # ddof 1: 0.00707
    assert rows[0]["abs_rel_per_seed"] == [0.120, 0.130]
    single = aggregate_seeds(_runs()[:1], ["abs_rel"])
    assert single[0]["abs_rel"] == 0.120 and single[0]["abs_rel_std"] is None  # one seed: no spread to print
    assert "±" not in markdown_table(COLUMNS[:2], [{"method": "SP", **single[0]}])
    missing = aggregate_seeds([{"key": "x", "abs_rel": None}, {"key": "x", "abs_rel": 0.1}], ["abs_rel"])
    assert missing[0]["abs_rel"] is None


def test_bold_only_where_the_difference_exceeds_the_spread():
    rows = aggregate_seeds(_runs(), ["abs_rel", "a1"])
    best = best_rows(COLUMNS, rows)
    # Abs Rel: 0.125 +- 0.007 against 0.155 +- 0.007: clear. d1: 0.85 +- 0.014 against 0.86 +- 0.014: inside.
    assert best == {"abs_rel": {0}, "a1": set()}
    table = markdown_table(COLUMNS, rows)
    assert "| SP | **0.125 ± 0.007** | 0.850 ± 0.014 |" in table
    assert "| RC | 0.155 ± 0.007 | 0.860 ± 0.014 |" in table
    assert r"\textbf{0.125 $\pm$ 0.007}" in latex_table(COLUMNS, rows)


def test_rows_without_seeds_keep_the_printed_value_rule():
    rows = [{"method": "a", "abs_rel": 0.1234, "a1": 0.9}, {"method": "b", "abs_rel": 0.1231, "a1": 0.8}]
    # Both print 0.123: both bold, as the paper's tables do.
    assert best_rows(COLUMNS, rows) == {"abs_rel": {0, 1}, "a1": {0}}
    assert "±" not in markdown_table(COLUMNS, rows)


def test_the_ablation_driver_trains_every_variant_once_per_seed(capsys, tmp_path):
    status = ablation.main(["--seeds", "0", "1", "--dry-run", "--runs-dir", str(tmp_path), "--no-progress"])
    assert status == 0
    commands = [line for line in capsys.readouterr().out.splitlines() if "superdepth.train" in line]
    assert len(commands) == 10  # 5 variants x 2 seeds
    assert sum(" seed=0" in c for c in commands) == 5 and sum(" seed=1" in c for c in commands) == 5
    assert sum("experiment=paper_godard_fullres" in c for c in commands) == 2


def test_the_sweep_trains_every_model_and_resolution_once_per_seed(capsys, tmp_path):
    from superdepth.tables import resolution_sweep

    argv = ["--seeds", "3", "4", "--resolutions", "192x64 256x96 384x128", "--dry-run", "--runs-dir", str(tmp_path)]
    assert resolution_sweep.main([*argv, "--no-progress"]) == 0
    commands = [line for line in capsys.readouterr().out.splitlines() if "superdepth.train" in line]
    assert len(commands) == 12  # 2 models x 3 resolutions x 2 seeds
    for seed in (3, 4):
        for experiment in ("paper_godard_fullres", "paper_sp"):
            mine = [c for c in commands if f" seed={seed}" in c and f"experiment={experiment} " in c]
            assert sorted(c.split("resolution=")[1].split()[0] for c in mine) == ["192x64", "256x96", "384x128"]


def test_the_default_sweep_is_the_issue_protocol(capsys, tmp_path):
    """The published sweep: the paper's baseline and Ours-SP on the 1280x384 world, three resolutions spanning a
    factor 4 in width at or below the world's size, the same number of epochs everywhere, two seeds."""
    from superdepth.tables import resolution_sweep

    assert resolution_sweep.main(["--dry-run", "--runs-dir", str(tmp_path), "--no-progress"]) == 0
    commands = [line for line in capsys.readouterr().out.splitlines() if "superdepth.train" in line]
    world = OmegaConf.load(CONF_DIR / "data" / "synthetic_hires.yaml").world
    assert all("data=synthetic_hires" in c for c in commands)
    sizes = {tuple(map(int, c.split("resolution=")[1].split()[0].split("x"))) for c in commands}
    widths = sorted(w for w, _ in sizes)
    assert len(sizes) >= 3 and widths[-1] >= 4 * widths[0]
    assert all(w <= world.width and h <= world.height for w, h in sizes)
    epochs = {c.split("trainer.max_epochs=")[1].split()[0] for c in commands}
    assert len(epochs) == 1 and all("trainer.max_steps=-1" in c for c in commands)
    assert {c.split(" seed=")[1].split()[0] for c in commands} == {"0", "1"}
    assert {c.split("experiment=")[1].split()[0] for c in commands} == {"paper_godard_fullres", "paper_sp"}


def test_the_sweep_tables_rank_each_model_on_its_own_and_keep_the_spread(tmp_path):
    from superdepth.tables import resolution_sweep
    from superdepth.tables.formatting import aggregate_seeds

    runs = []
    for seed, noise in ((0, 0.0), (1, 0.002)):
        for model, key, base in (("Godard + full-res loss", "g", 0.20), ("Ours-SP", "sp", 0.10)):
            for resolution, gain in (("128x32", 0.0), ("256x64", 0.05)):
                value = base - gain * base + noise
                metrics = {c.key: value for c in resolution_sweep.DEPTH_COLUMNS}
                metrics.update(a1=1 - value, a2=1 - value / 2, a3=1 - value / 3)
                runs.append({"model": model, "model_key": key, "resolution": resolution, "seed": seed,
                             "group": f"{key}@{resolution}", "global_step": 10, "wall_time_s": 60.0,
                             "num_images": 4, "run_dir": str(tmp_path / "none"), **metrics})  # fmt: skip
    rows = aggregate_seeds(runs, [c.key for c in resolution_sweep.DEPTH_COLUMNS] + ["num_images"], group="group")
    assert [(r["model"], r["resolution"], r["seeds"]) for r in rows] == [
        ("Godard + full-res loss", "128x32", [0, 1]), ("Godard + full-res loss", "256x64", [0, 1]),
        ("Ours-SP", "128x32", [0, 1]), ("Ours-SP", "256x64", [0, 1]),
    ]  # fmt: skip
    assert rows[0]["abs_rel"] == pytest.approx(0.201) and rows[0]["abs_rel_std"] == pytest.approx(0.002 / 2**0.5)
    cfg = OmegaConf.create({"output": str(tmp_path / "sweep"), "data": "synthetic_hires",
                            "evaluation": {"crop": "garg", "max_depth": 80.0, "median_scaling": False}})  # fmt: skip
    resolution_sweep.write_sweep(rows, cfg, "python experiments/resolution_sweep.py", 120.0)
    md = (tmp_path / "sweep.md").read_text()
    godard, sp = md.split("### Ours-SP")
    # Each model's better resolution is bold in its own table (0.190 vs 0.201: clear of the 0.0014 spreads).
    assert "| 256x64 | **0.191 ± 0.001** |" in godard and "| 256x64 | **0.096 ± 0.001** |" in sp
    record = json.loads((tmp_path / "sweep.json").read_text())
    change = record["relative_change_percent"]
    assert change["Ours-SP"][1]["abs_rel"] == pytest.approx(100 * (0.096 - 0.101) / 0.101)
    assert (tmp_path / "sweep.tex").read_text().count(r"\begin{table}") == 2
    assert (tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"


def test_the_odometry_table_trains_both_stages_once_per_seed(capsys, tmp_path):
    from superdepth.tables import odometry_table

    argv = ["--seeds", "0", "1", "--dry-run", "--runs-dir", str(tmp_path), "--no-progress"]
    assert odometry_table.main(argv) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if "superdepth." in line]
    trainings = [line for line in lines if "superdepth.train" in line]
    assert len(lines) == 6 and len(trainings) == 4  # per seed: stereo, pose, evaluation
    for seed in (0, 1):
        mine = [line for line in trainings if f" seed={seed}" in line]
        assert [("experiment=paper_sp" in line, "experiment=paper_pose" in line) for line in mine] == [
            (True, False),
            (False, True),
        ]


def test_odometry_rows_over_seeds_are_means_with_spreads(monkeypatch):
    from superdepth.tables import odometry_table

    def evaluation(t_rel: float) -> dict:
        scores = {"t_rel": t_rel, "r_rel": t_rel / 10, "ate": 2 * t_rel, "snippet_ate": t_rel / 100}
        return {
            "sequences": {"13": {"role": "test", "length_m": 1000.0, **scores}},
            "averages": {
                "train": {"sequences": [], **scores},
                "test": {"sequences": ["13"], **scores},
                "overall": {"sequences": ["13"], **scores},
            },
            "baselines": {
                "constant_velocity": {
                    "sequences": {"13": {"t_rel": 50.0, "r_rel": 5.0, "ate": 9.0, "snippet_ate": 0.5}},
                    "averages": {
                        k: {"t_rel": 50.0, "r_rel": 5.0, "ate": 9.0, "snippet_ate": 0.5}
                        for k in ("train", "test", "overall")
                    },
                }
            },
        }

    seen = []

    def fake_run(cfg, extra, dry_run, progress):
        seed = int(next(o for o in extra if o.startswith("seed=")).split("=")[1])
        seen.append(seed)
        return {"stereo_run": f"s{seed}", "pose_run": f"p{seed}", "evaluation": evaluation(10.0 + 2 * seed)}

    monkeypatch.setattr(odometry_table, "_odometry_runs_of_seed", fake_run)
    result = odometry_table.odometry_runs(OmegaConf.create({"seeds": [0, 1]}), [])
    assert seen == [0, 1] and result["pose_run"] == "p0" and [e["pose_run"] for e in result["per_seed"]] == ["p0", "p1"]
    by_sequence = {row["sequence"]: row for row in result["rows"]}
    assert list(by_sequence) == ["13", "Test avg", "Overall avg"]  # no train sequence: no Train avg row
    assert by_sequence["13"]["t_rel"] == pytest.approx(11.0) and by_sequence["13"]["t_rel_std"] == pytest.approx(2**0.5)
    assert by_sequence["13"]["ate"] == pytest.approx(22.0) and by_sequence["13"]["cv_t_rel_std"] == 0.0  # same values
    assert by_sequence["13"]["snippet_ate"] == pytest.approx(0.11) and by_sequence["13"]["cv_snippet_ate"] == 0.5
    assert by_sequence["13"]["seeds"] == [0, 1]
    # Printed as mean ± std (the table's note says so), the constant-velocity columns as their one value.
    table = markdown_table(odometry_table.ODOMETRY_COLUMNS, result["rows"])
    row_13 = next(line for line in table.splitlines() if line.startswith("| 13 "))
    assert "| 11.00 ± 1.41 |" in row_13 and "| 22.00 ± 2.83 |" in row_13 and "| 0.110 ± 0.014 |" in row_13
    assert "| 50.00 |" in row_13 and "50.00 ±" not in row_13


def test_the_training_notes_name_the_machine_and_precision_of_each_seed():
    fast = {"cpu": "Xeon", "cores": 2, "cuda": None}
    runs = [
        {"key": "sp", "method": "Ours-SP", "seed": 0, "abs_rel": 0.1, "global_step": 792, "wall_time_s": 600.0,
         "host": fast, "precision": "bf16-mixed"},
        {"key": "sp", "method": "Ours-SP", "seed": 1, "abs_rel": 0.2, "global_step": 792, "wall_time_s": 1800.0,
         "host": {"cpu": "EPYC", "cores": 2, "cuda": None}, "precision": "32-true"},
        {"key": "fa", "method": "Ours-FA", "seed": 1, "abs_rel": 0.2, "global_step": 266, "wall_time_s": 60.0,
         "host": None, "precision": None},
    ]  # fmt: skip
    notes = ablation.training_notes(aggregate_seeds(runs, ["abs_rel"]))
    assert notes == [
        "Training, seed 0 (Xeon, 2 cores, precision bf16-mixed): Ours-SP 792 steps in 10.0 min.",
        "Training, seed 1 (EPYC, 2 cores, precision 32-true): Ours-SP 792 steps in 30.0 min.",
        "Training, seed 1 (machine not recorded, precision not recorded): Ours-FA 266 steps in 1.0 min.",
    ]
    gpu = ablation.training_notes([{**runs[0], "host": {**fast, "cuda": "NVIDIA H100"}}])
    assert gpu == [
        "Training, seed 0 (NVIDIA H100 (Xeon, 2 cores), precision bf16-mixed): Ours-SP 792 steps in 10.0 min."
    ]
    # The code and the day a run finished, where its metrics.json recorded them; runs of two commits get two lines.
    coded = [
        {**runs[0], "code": {"version": "0.1.0", "commit": "de1f75b88a15"}, "finished_at": "2026-12-22T15:49:04Z"},
        {**runs[0], "key": "fa", "method": "Ours-FA", "code": {"version": "0.1.0", "commit": "af873a0c1d2e-dirty"}},
    ]
    assert ablation.training_notes(aggregate_seeds(coded, ["abs_rel"])) == [
        "Training, seed 0 (Xeon, 2 cores, precision bf16-mixed, code de1f75b88a15, finished 2026-12-22): "
        "Ours-SP 792 steps in 10.0 min.",
        "Training, seed 0 (Xeon, 2 cores, precision bf16-mixed, code af873a0c1d2e-dirty): "
        "Ours-FA 792 steps in 10.0 min.",
    ]


def test_the_constant_depth_note_says_when_it_was_scored_under_another_protocol():
    constant = {"constant_depth_m": 12.34, "abs_rel": 0.5, "rmse": 13.0, "a1": 0.2,
                "protocol": {"crop": "garg", "min_depth": 1e-3, "max_depth": 80.0}}  # fmt: skip
    same = {"crop": "garg", "min_depth": 1e-3, "max_depth": 80.0, "median_scaling": False, "post_process": False}
    assert ablation.constant_depth_note(constant, same) == (
        "For scale: the best constant depth (12.3 m, the split's median) scores Abs Rel 0.500, RMSE 13.000, "
        "δ<1.25 0.200."
    )
    capped = {**same, "max_depth": 50.0}  # eval.max_depth=50: the table's numbers are not the note's
    assert ablation.constant_depth_note(constant, capped).endswith(
        "under the training runs' protocol (crop garg, 0.001-80 m), not this table's."
    )
    recorded_before = {k: v for k, v in constant.items() if k != "protocol"}  # metrics.json before 2026-12-22
    assert ablation.constant_depth_note(recorded_before, capped).endswith("δ<1.25 0.200.")
