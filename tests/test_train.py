"""Training: the LightningModule per up-sampler and stage, the Hydra entry point, resume, multirun, DDP, errors.

Everything runs on a tiny synthetic world (4 drives x 8 frames at 160x48, rendered once per module) at
128x64, mostly with a slimmed DispNet (width_multiplier 0.25) so that whole fits take seconds.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra.errors import MissingConfigException

import superdepth
from superdepth.checkpoint import load_checkpoint, load_module
from superdepth.precision import auto_cpu_precision
from superdepth.provenance import code_identity
from superdepth.system import NonFiniteLossError

from helpers.runs import compose_train, write_tampered_checkpoint

UPSAMPLERS = ("resize_conv", "deconv", "subpixel", "bilinear")

# Steps called outside a Trainer log into nothing; Lightning says so on every call.
pytestmark = pytest.mark.filterwarnings("ignore:You are trying to `self.log\\(\\)` but the `self.trainer`")


def tiny_overrides(cache: Path, *extra: str, slim: bool = True) -> list[str]:
    overrides = [
        "resolution=128x64",
        f"data.world_root={cache}/world",
        "data.world.drives=4",
        "data.world.frames=8",
        "data.world.width=160",
        "data.world.height=48",
        "data.world.workers=1",
        "data.world.progress=false",
        "data.num_workers=0",
        "data.batch_size=2",
        "trainer.max_epochs=-1",
        "trainer.check_val_every_n_epoch=1",
        "trainer.log_every_n_steps=1",
        "progress_bar=false",
        "model.log_images_every_n_steps=2",
    ]
    if slim:
        overrides.append("model.depth_net.width_multiplier=0.25")
    return overrides + list(extra)


def no_augmentation() -> list[str]:
    return ["data.augment.flip_probability=0", "data.augment.colour.probability=0"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("train")
    from superdepth.data.synthetic import ensure_world

    ensure_world(root / "world", drives=4, frames=8, width=160, height=48, progress=False)
    return root


def _datamodule_and_module(cfg):
    import hydra

    datamodule = hydra.utils.instantiate(cfg.data)
    datamodule.prepare_data()
    datamodule.setup("fit")
    module = hydra.utils.instantiate(cfg.model)
    return datamodule, module


@pytest.mark.parametrize("upsampler", UPSAMPLERS)
def test_one_training_step_per_upsampler(cache, upsampler):
    cfg = compose_train(tiny_overrides(cache, f"upsampler={upsampler}", slim=False))
    datamodule, module = _datamodule_and_module(cfg)
    batch = next(iter(datamodule.train_dataloader()))
    loss = module.training_step(batch, 0)
    assert torch.isfinite(loss) and loss > 0
    loss.backward()
    grads = [p.grad for p in module.depth_net.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    branch_grads = [
        p.grad.abs().sum() for n, p in module.depth_net.named_parameters() if "disp" in n and p.grad is not None
    ]
    assert branch_grads and sum(branch_grads) > 0


def test_one_training_step_of_the_pose_stage(cache):
    cfg = compose_train(tiny_overrides(cache, "experiment=paper_pose", "data=synthetic", "init_from=null"))
    datamodule, module = _datamodule_and_module(cfg)
    batch = next(iter(datamodule.train_dataloader()))
    assert batch["context"].shape[1] == 2
    loss = module.training_step(batch, 0)
    loss.backward()
    pose_grads = [p.grad for p in module.pose_net.parameters() if p.grad is not None]
    # The gradient reaches the pose net (and only through the multi-view loss).
    assert pose_grads and sum(float(g.abs().sum()) for g in pose_grads) > 0
    assert any(p.grad is not None for p in module.depth_net.parameters())  # joint: the depth net trains too


def test_freeze_depth_trains_the_pose_net_alone(cache):
    cfg = compose_train(
        tiny_overrides(cache, "experiment=paper_pose", "data=synthetic", "init_from=null", "model.freeze_depth=true")
    )
    datamodule, module = _datamodule_and_module(cfg)
    batch = next(iter(datamodule.train_dataloader()))
    loss, terms, _ = module.objective(batch)
    assert terms and all(key.startswith("pose/") for key in terms)  # no stereo loss
    loss.backward()
    assert all(p.grad is None for p in module.depth_net.parameters())
    assert sum(float(p.grad.abs().sum()) for p in module.pose_net.parameters() if p.grad is not None) > 0
    optimizer = module.configure_optimizers()["optimizer"]
    optimised = {id(p) for group in optimizer.param_groups for p in group["params"]}
    assert optimised == {id(p) for p in module.pose_net.parameters()}
    module.train()
    assert not module.depth_net.training and module.pose_net.training


def test_short_overfit_decreases_the_loss(cache):
    cfg = compose_train(tiny_overrides(cache, "upsampler=subpixel", "model.optimizer.lr=5e-4", *no_augmentation()))
    datamodule, module = _datamodule_and_module(cfg)
    batch = next(iter(datamodule.train_dataloader()))
    optimizer = module.configure_optimizers()["optimizer"]
    losses = []
    for step in range(60):
        optimizer.zero_grad()
        loss = module.training_step(batch, step)
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    assert min(losses[-5:]) < 0.7 * losses[0]


def test_nonfinite_loss_stops_with_the_step_and_terms(cache):
    cfg = compose_train(tiny_overrides(cache))
    datamodule, module = _datamodule_and_module(cfg)
    batch = next(iter(datamodule.train_dataloader()))
    batch = dict(batch, image=batch["image"].clone())
    batch["image"][0, 0, 0, 0] = float("nan")
    with pytest.raises(NonFiniteLossError, match=r"global step 0 .*stereo/photometric="):
        module.training_step(batch, 0)
    module.on_nonfinite = "skip"
    assert module.training_step(batch, 0) is None


def _run(cache: Path, run_dir: Path, *overrides: str) -> dict:
    from superdepth.train import run

    cfg = compose_train(tiny_overrides(cache, *overrides))
    return run(cfg, run_dir=run_dir)


def test_fit_writes_checkpoints_metrics_and_a_loadable_checkpoint(cache, tmp_path):
    result = _run(cache, tmp_path / "run", "trainer.max_steps=4")
    run_dir = tmp_path / "run"
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert set(metrics["test"]) >= {"abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3"}
    assert metrics["test"] == result["test"] and metrics["global_step"] == 4
    assert metrics["constant_depth_baseline"]["abs_rel"] > 0
    assert metrics["constant_depth_baseline"]["protocol"] == {"crop": "garg", "min_depth": 1e-3, "max_depth": 80.0}
    assert metrics["config"]["resolution"] == "128x64"
    assert metrics["train_batch"] == {"total": 2, "per_process": 2, "processes": 1}
    # Which code made it and when: this checkout's commit (git describe, -dirty with local changes), a UTC time.
    assert metrics["code"] == code_identity() and metrics["code"]["version"] == superdepth.__version__
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", metrics["finished_at"])
    # trainer=cpu asks for precision=auto; what the run records is the precision it trained with.
    assert metrics["config"]["precision"] == auto_cpu_precision()[0]
    assert (run_dir / "checkpoints" / "last.ckpt").is_file()
    assert any((run_dir / "tensorboard").iterdir())
    # A checkpoint is data: weights_only loading works, and its saved config rebuilds the same model.
    checkpoint = torch.load(run_dir / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    module, cfg = load_module(run_dir / "checkpoints" / "last.ckpt")
    assert cfg.resolution.width == 128 and cfg.trainer.precision == auto_cpu_precision()[0]
    for name, tensor in module.state_dict().items():
        torch.testing.assert_close(tensor, checkpoint["state_dict"][name], rtol=0, atol=0)
    image = torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        assert module(image)[0].shape == (1, 1, 64, 128)


def test_tampered_checkpoint_is_refused_without_running_code(tmp_path):
    from superdepth.checkpoint import CheckpointError

    evil = tmp_path / "evil.ckpt"
    marker = write_tampered_checkpoint(evil)
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(evil)
    assert not marker.exists()


def test_resume_from_last_continues_at_the_saved_step_with_identical_state(cache, tmp_path):
    common = ("trainer.max_steps=6", "model.optimizer.lr=2e-4", "seed=3", *no_augmentation())
    _run(cache, tmp_path / "straight", *common)
    # 12 training samples at batch 2: 6 batches per epoch, so step 3 is mid-epoch.
    interrupted = tmp_path / "resumed"
    first = _run(cache, interrupted, "trainer.max_steps=3", *common[1:])
    saved = load_checkpoint(interrupted / "checkpoints" / "last.ckpt")
    assert saved["global_step"] == 3
    # The run's clock is in the checkpoint: the resumed run's wall time counts the first invocation up to it.
    carried = saved["callbacks"]["RunClock"]["elapsed_s"]
    assert 0 < carried < first["wall_time_s"] and first["wall_time_before_resume_s"] == 0
    second = _run(cache, interrupted, "ckpt_path=last", *common)
    assert second["wall_time_before_resume_s"] == pytest.approx(carried, abs=0.051)
    assert second["wall_time_s"] > carried + 0.5  # plus this invocation's own set-up, steps and test
    written = json.loads((interrupted / "metrics.json").read_text())
    assert written["wall_time_s"] == second["wall_time_s"]
    # The test after fit restored the best checkpoint, callbacks included, and left the run's clock alone.
    best = load_checkpoint(second["checkpoint"])["callbacks"]["RunClock"]["elapsed_s"]
    assert carried < best < second["wall_time_s"]
    straight = load_checkpoint(tmp_path / "straight" / "checkpoints" / "last.ckpt")
    resumed = load_checkpoint(interrupted / "checkpoints" / "last.ckpt")
    assert resumed["global_step"] == straight["global_step"] == 6
    # Same data order and same optimiser state: the resumed run ends with the same weights and Adam moments.
    for name, tensor in straight["state_dict"].items():
        torch.testing.assert_close(resumed["state_dict"][name], tensor, rtol=1e-5, atol=1e-6)
    for a, b in zip(
        straight["optimizer_states"][0]["state"].values(), resumed["optimizer_states"][0]["state"].values()
    ):
        torch.testing.assert_close(a["exp_avg"], b["exp_avg"], rtol=1e-4, atol=1e-7)
    assert straight["lr_schedulers"] == resumed["lr_schedulers"]


def test_last_checkpoint_names_the_best_checkpoint_on_disk_and_a_resume_tests_it(cache, tmp_path, monkeypatch):
    # Every validation is a new best (val/step, mode=max), so each one deletes the best file before it. last.ckpt
    # written before ModelCheckpoint had moved on named that deleted file, and a resumed run then tested its last
    # weights instead of its best, saying nothing.
    best = [
        "+callbacks.step_metric._target_=helpers.step_metric.StepAsValidationMetric",
        "callbacks.model_checkpoint.monitor=val/step",
        "callbacks.model_checkpoint.mode=max",
        "+trainer.limit_train_batches=2",
        "trainer.max_steps=-1",
    ]
    run_dir = tmp_path / "run"
    first = _run(cache, run_dir, "trainer.max_epochs=2", *best)
    assert Path(first["checkpoint"]).name == "best-001-000004.ckpt"
    saved = torch.load(run_dir / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    (state,) = [v for k, v in saved["callbacks"].items() if k.startswith("ModelCheckpoint")]
    assert Path(state["best_model_path"]).name == "best-001-000004.ckpt" and Path(state["best_model_path"]).is_file()
    monkeypatch.setenv("SUPERDEPTH_TRUSTED_TARGETS", "helpers.step_metric.StepAsValidationMetric")  # its stored config
    resumed = _run(cache, run_dir, "trainer.max_epochs=3", "ckpt_path=last", *best)
    assert Path(resumed["checkpoint"]).name == "best-002-000006.ckpt"
    assert sorted(p.name for p in (run_dir / "checkpoints").glob("best-*.ckpt")) == ["best-002-000006.ckpt"]


def test_resume_without_a_checkpoint_names_the_missing_file(cache, tmp_path):
    from superdepth.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match=r"ckpt_path=last: no .*last.ckpt"):
        _run(cache, tmp_path / "empty", "ckpt_path=last")


def _cli(cache: Path, *args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, SUPERDEPTH_CACHE=str(cache))
    # Flags (-m) first, as Hydra's parser wants; the test's own overrides after the tiny defaults, which they
    # replace (data.batch_size=2, ...).
    flags, overrides = [a for a in args if a.startswith("-")], [a for a in args if not a.startswith("-")]
    command = [sys.executable, "-m", "superdepth.train", *flags, *tiny_overrides(cache), *overrides]
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=timeout)


def test_multirun_over_two_upsamplers_writes_two_run_dirs(cache, tmp_path):
    result = _cli(cache, "-m", "upsampler=resize_conv,subpixel", "trainer.max_steps=2", f"hydra.sweep.dir={tmp_path}")
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = sorted(tmp_path.glob("*/metrics.json"))
    assert len(metrics) == 2
    choices = {json.loads(m.read_text())["config"]["choices"]["upsampler"] for m in metrics}
    assert choices == {"resize_conv", "subpixel"}


def test_a_refused_point_of_a_multirun_leaves_the_other_points_running(cache, tmp_path):
    # trainer.max_steps=0 is refused before any data is read; until 2026-12-22 that refusal (a SystemExit) ended
    # the whole sweep, so the points after it never ran.
    result = _cli(cache, "-m", "trainer.max_steps=0,1", f"hydra.sweep.dir={tmp_path}")
    assert result.returncode != 0  # Hydra fails the sweep at its end
    assert "superdepth-train: error: trainer.max_steps=0" in result.stderr
    (metrics,) = tmp_path.glob("*/metrics.json")
    assert metrics.parent.name == "1" and json.loads(metrics.read_text())["global_step"] == 1


def test_two_process_ddp_on_cpu_syncs_metrics(cache, tmp_path):
    run_dir = tmp_path / "ddp"
    result = _cli(
        cache,
        "trainer.devices=2",
        "trainer.strategy=ddp",
        "trainer.precision=32-true",
        "trainer.max_steps=2",
        "report_baseline=false",
        "data.batch_size=4",
        f"hydra.run.dir={run_dir}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    written = json.loads((run_dir / "metrics.json").read_text())
    assert written["world_size"] == 2
    # data.batch_size is the total: each of the 2 processes was fed 2 samples a step.
    assert written["train_batch"] == {"total": 4, "per_process": 2, "processes": 2}
    ddp_metrics = written["test"]
    # The checkpoint the DDP run tested, evaluated by one process over the whole test split.
    import hydra
    import lightning.pytorch as pl

    module, cfg = load_module(written["checkpoint"])
    datamodule = hydra.utils.instantiate(cfg.data)
    trainer = pl.Trainer(accelerator="cpu", devices=1, logger=False, enable_progress_bar=False, precision="32-true")
    single = trainer.test(module, datamodule=datamodule, verbose=False)[0]
    assert single["test/num_images"] == ddp_metrics["num_images"]
    for key in ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3"):
        assert single[f"test/{key}"] == pytest.approx(ddp_metrics[key], rel=1e-5), key


def test_a_total_batch_that_does_not_divide_over_the_processes_is_refused_before_training(cache, tmp_path):
    run_dir = tmp_path / "odd"
    result = _cli(cache, "trainer.devices=2", "trainer.strategy=ddp", "trainer.max_steps=1", "data.batch_size=3",
                  f"hydra.run.dir={run_dir}")  # fmt: skip
    assert result.returncode == 2, result.stderr[-3000:]
    assert "data.batch_size=3 is the total training batch and must divide evenly over the 2 processes" in result.stderr
    assert not (run_dir / "checkpoints").exists()


def test_unknown_upsampler_lists_the_choices(cache):
    with pytest.raises(MissingConfigException) as error:
        compose_train(tiny_overrides(cache, "upsampler=nearest_magic"))
    message = str(error.value)
    assert all(name in message for name in UPSAMPLERS)


def test_unknown_resolution_lists_the_choices(cache):
    with pytest.raises(MissingConfigException) as error:
        compose_train(tiny_overrides(cache, "resolution=999x333"))
    assert "1024x384" in str(error.value) and "128x64" in str(error.value)


def test_resolution_not_multiple_of_32_is_refused_before_any_data_is_read(tmp_path):
    from superdepth.train import run

    cfg = compose_train(tiny_overrides(tmp_path, "resolution.width=100", "resolution.height=50"))
    with pytest.raises(ValueError, match=r"100x50 is not a multiple of 32.*nearest valid size is 96x64"):
        run(cfg, run_dir=tmp_path / "run")
    assert not (tmp_path / "world").exists()


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("model.optimizer.lr=-1", "model.optimizer.lr=-1: must be a positive, finite number"),
        ("model.optimizer.lr=nan", "model.optimizer.lr=nan: must be a positive, finite number"),
        ("seed=abc", "seed='abc': must be an integer"),
        ("data.batch_size=0", "data.batch_size=0: must be a positive integer"),
        ("trainer.max_steps=2.5", "trainer.max_steps=2.5: must be -1 or a positive integer"),
        # Lightning's own refusal was a bare AssertionError, after the run folder was made.
        ("trainer.max_epochs=2.5", "trainer.max_epochs=2.5: must be null, -1 or a positive integer"),
        ("checkpoint_every_n_steps=0", "checkpoint_every_n_steps=0: must be null or a positive integer"),
    ],
)
def test_bad_config_values_are_refused_naming_the_key_before_any_data_is_read(tmp_path, override, named):
    from superdepth.errors import ConfigError
    from superdepth.train import run

    with pytest.raises(ConfigError) as refused:
        run(compose_train(tiny_overrides(tmp_path, override)), run_dir=tmp_path / "run")
    assert str(refused.value) == named
    assert not (tmp_path / "world").exists() and not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("override", "named"),
    [
        (
            "model.depth_net.max_disparity=-1",
            "model (superdepth.networks.dispnet.DispNet): max_disparity must be > 0 (a fraction of image width), "
            "got -1",
        ),
        (
            "data.augment.flip_mode=sideways",
            "data (superdepth.data.datamodule.KittiDataModule): data.augment.flip_mode must be one of",
        ),
        ("+model.depth_net.no_such_option=1", "model (superdepth.networks.dispnet.DispNet): "),
    ],
)
def test_a_value_a_class_refuses_is_one_line_naming_the_node_and_the_class(cache, tmp_path, override, named):
    # Hydra's own message spans lines and came with the whole traceback (exit 1).
    from superdepth.errors import ConfigError

    with pytest.raises(ConfigError) as refused:
        _run(cache, tmp_path / "run", override)
    assert str(refused.value).startswith(named) and "\n" not in str(refused.value)


def test_a_run_dir_that_is_a_file_is_refused(tmp_path):
    from superdepth.errors import ConfigError
    from superdepth.train import run

    (tmp_path / "run").write_text("not a folder")
    with pytest.raises(ConfigError, match=r"hydra.run.dir=.*run: is a file, not a folder"):
        run(compose_train(tiny_overrides(tmp_path)), run_dir=tmp_path / "run")


def test_user_errors_are_one_line_on_the_command_line(cache, tmp_path):
    result = _cli(cache, "model.optimizer.lr=-1", f"hydra.run.dir={tmp_path / 'run'}")
    assert result.returncode == 2, result.stderr[-3000:]
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if "error" in line.lower()]
    assert errors == ["superdepth-train: error: model.optimizer.lr=-1: must be a positive, finite number"]


def test_mirror_flips_are_refused_where_the_stereo_loss_trains(tmp_path):
    from superdepth.train import run

    for extra in ([], ["experiment=paper_pose", "data=synthetic", "init_from=null"]):
        cfg = compose_train(tiny_overrides(tmp_path, "data.augment.flip_mode=mirror", *extra))
        with pytest.raises(ValueError, match="flip_mode=mirror.*model.freeze_depth=true"):
            run(cfg, run_dir=tmp_path / "run")
    assert not (tmp_path / "world").exists()


def test_missing_kitti_root_names_the_path_and_the_readme_section(tmp_path):
    from superdepth.train import run

    missing = tmp_path / "no_kitti_here"
    cfg = compose_train(["data=kitti_eigen", f"data.root={missing}", "progress_bar=false", "trainer.max_steps=1"])
    with pytest.raises(Exception, match="Using KITTI") as error:
        run(cfg, run_dir=tmp_path / "run")
    assert str(missing) in str(error.value)


def test_the_godard_full_resolution_row_composes_and_trains(cache, tmp_path):
    cfg = compose_train(tiny_overrides(cache, "experiment=paper_godard_fullres"))
    assert cfg.model.depth_net.disp_resolution == "native" and cfg.model.stereo_loss.full_resolution is True
    assert cfg.upsampler._target_.endswith("ResizeConv")  # the baseline's branches, at native scale
    import hydra

    module = hydra.utils.instantiate(cfg.model)
    pyramid = module(torch.rand(1, 3, 64, 128))
    assert [tuple(d.shape[-2:]) for d in pyramid] == [(64, 128), (32, 64), (16, 32), (8, 16)]
    result = _run(cache, tmp_path / "godard", "experiment=paper_godard_fullres", "trainer.max_steps=2")
    assert result["global_step"] == 2 and math.isfinite(result["test"]["abs_rel"])
