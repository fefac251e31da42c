"""A checkpoint's stored config is data: no entry point imports or calls what it names unless it is on the
allowlist, wherever the payload hides (nested, in a list, in _args_, under _partial_, in the data config)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir
from PIL import Image

from superdepth.checkpoint import CheckpointError, load_checkpoint, saved_config
from superdepth.config import CONF_DIR
from superdepth.trusted_targets import (
    TRUSTED_TARGETS,
    TRUSTED_TARGETS_ENV,
    UntrustedConfigError,
    check_trusted_config,
)

from helpers.runs import (
    PAYLOAD_PLACES,
    code_payload,
    tiny_world_overrides,
    write_config_payload_checkpoint,
)


@pytest.fixture(scope="module")
def real_checkpoint(one_step_checkpoint) -> Path:
    return one_step_checkpoint


def _compose(config: str, overrides: list[str]):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config, overrides=overrides)


def _predict(checkpoint: Path, tmp: Path) -> None:
    from superdepth.predict import predict

    image = tmp / "frame.png"
    Image.fromarray(np.zeros((64, 128, 3), np.uint8)).save(image)
    predict(
        _compose(
            "predict", [f"checkpoint={checkpoint}", f"input={image}", f"output_dir={tmp / 'out'}", "progress_bar=false"]
        )
    )


def _evaluate(checkpoint: Path, tmp: Path) -> None:
    from superdepth.evaluation.depth import evaluate_depth

    evaluate_depth(
        _compose(
            "eval", [f"checkpoint={checkpoint}", f"output_dir={tmp / 'out'}", "progress_bar=false", "num_workers=0"]
        )
    )


def _evaluate_odometry(checkpoint: Path, tmp: Path) -> None:
    from superdepth.evaluation.odometry import evaluate_odometry

    evaluate_odometry(
        _compose(
            "eval",
            [
                "task=odometry",
                f"checkpoint={checkpoint}",
                f"output_dir={tmp / 'out'}",
                "progress_bar=false",
                "num_workers=0",
            ],
        )
    )


def _export(checkpoint: Path, tmp: Path) -> None:
    from superdepth.export import export

    export(_compose("export", [f"checkpoint={checkpoint}", f"output_dir={tmp / 'out'}"]))


def _train_with(key: str):
    def train(checkpoint: Path, tmp: Path) -> None:
        from superdepth.train import run

        overrides = [
            *tiny_world_overrides(tmp / "world"),
            "resolution=128x64",
            "trainer.max_steps=1",
            "progress_bar=false",
            "report_baseline=false",
            "model.depth_net.width_multiplier=0.25",
            f"{key}={checkpoint}",
        ]
        run(_compose("train", overrides), run_dir=tmp / "run")

    return train


ENTRY_POINTS = {
    "predict": _predict,
    "eval": _evaluate,
    "eval task=odometry": _evaluate_odometry,
    "export": _export,
    "init_from=": _train_with("init_from"),
    "ckpt_path=": _train_with("ckpt_path"),
}


@pytest.mark.parametrize("place", sorted(PAYLOAD_PLACES))
@pytest.mark.parametrize("entry_point", sorted(ENTRY_POINTS))
def test_no_entry_point_runs_code_from_a_checkpoint_config(real_checkpoint, tmp_path, entry_point, place):
    evil = tmp_path / "evil.ckpt"
    marker, key_path = write_config_payload_checkpoint(real_checkpoint, evil, place)
    with pytest.raises(CheckpointError) as refused:
        ENTRY_POINTS[entry_point](evil, tmp_path)
    assert not marker.exists(), f"{entry_point}: the payload {place} ran"
    message = str(refused.value)
    assert str(evil) in message and key_path in message and "shutil.copyfile" in message


def test_the_real_checkpoint_passes_the_check(real_checkpoint):
    # The allowlist holds every class the real configs build: a checkpoint of ours is not refused.
    config = saved_config(load_checkpoint(real_checkpoint), real_checkpoint)
    assert config.model._target_ == "superdepth.system.SuperDepthModule"


def test_every_target_in_the_configs_is_trusted():
    named = set()

    def collect(node):
        if isinstance(node, dict):
            for key, value in node.items():
                if key == "_target_":
                    named.add(value)
                collect(value)
        elif isinstance(node, list):
            for value in node:
                collect(value)

    for path in CONF_DIR.rglob("*.yaml"):
        collect(yaml.safe_load(path.read_text()))
    assert named, "no _target_ found in conf/"
    assert named <= TRUSTED_TARGETS, f"conf/ names classes the checkpoint check would refuse: {named - TRUSTED_TARGETS}"


@pytest.mark.parametrize(
    ("config", "key_path"),
    [
        ({"a": {"b": [0, {"c": code_payload(Path("x"))}]}}, "a.b[1].c._target_"),
        (
            {"_target_": "superdepth.networks.posenet.PoseNet", "_args_": [code_payload(Path("x"))]},
            "_args_[0]._target_",
        ),
        (
            {"opt": {"_target_": "torch.optim.Adam", "_partial_": True, "betas": [code_payload(Path("x"))]}},
            "opt.betas[0]._target_",
        ),
        ({"a": {"_target_": 42}}, "a._target_"),
        ({"a": {"_partial_": {"_target_": "os.system"}}}, "a._partial_"),
        ({"a": "${oc.env:HOME}"}, "a"),
        ({"a": {"${oc.decode:x}": 1}}, "a.${oc.decode:x}"),
    ],
)
def test_check_names_the_key_path_of_the_first_offence(config, key_path):
    with pytest.raises(UntrustedConfigError) as refused:
        check_trusted_config(config, "file f.ckpt")
    assert str(refused.value).startswith(f"file f.ckpt: refused: {key_path} ")


def test_trusted_configs_and_user_trusted_classes_pass(monkeypatch):
    check_trusted_config(
        {
            "m": {"_target_": "superdepth.networks.posenet.PoseNet", "num_context": 2},
            "o": {"_target_": "torch.optim.AdamW", "_partial_": True, "lr": 1e-4},
        },
        "f",
    )
    with pytest.raises(UntrustedConfigError):
        check_trusted_config({"m": {"_target_": "my_lab.nets.MyNet"}}, "f")
    monkeypatch.setenv(TRUSTED_TARGETS_ENV, "my_lab.nets.MyNet, my_lab.nets.Other")
    check_trusted_config({"m": {"_target_": "my_lab.nets.MyNet"}}, "f")


# A stored config that is trusted but does not build (a checkpoint of another superdepth version): one line naming
# the file, as every unusable checkpoint, instead of Hydra's instantiation traceback.
def _drop_resolution(config: dict) -> None:
    del config["resolution"]


def _add_unknown_option(config: dict) -> None:
    config["model"]["depth_net"]["future_option"] = 1


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (_add_unknown_option, r"its stored model config does not build with this superdepth .*future_option"),
        (_drop_resolution, r"its stored config has no model and resolution"),
    ],
    ids=["unknown-option", "no-resolution"],
)
def test_a_stored_config_that_does_not_build_is_refused_naming_the_file(real_checkpoint, tmp_path, change, expected):
    import torch

    from superdepth.checkpoint import load_module

    checkpoint = torch.load(real_checkpoint, map_location="cpu", weights_only=True)
    change(checkpoint["superdepth"]["config"])
    path = tmp_path / "other_version.ckpt"
    torch.save(checkpoint, path)
    with pytest.raises(CheckpointError, match=expected) as refused:
        load_module(path)
    message = str(refused.value)
    assert message.startswith(f"checkpoint {path}: ") and "\n" not in message


def test_a_model_node_may_name_only_what_a_model_is_built_from(real_checkpoint, tmp_path):
    # The Trainer is on the allowlist (every run config names one), but loading builds the model node only: a
    # Trainer hidden in it would be constructed at load (it prints, picks devices, may create folders).
    import torch

    from superdepth.checkpoint import load_module

    checkpoint = torch.load(real_checkpoint, map_location="cpu", weights_only=True)
    checkpoint["superdepth"]["config"]["model"]["depth_net"]["extra"] = {"_target_": "lightning.pytorch.Trainer"}
    path = tmp_path / "trainer_in_model.ckpt"
    torch.save(checkpoint, path)
    expected = r"model\.depth_net\.extra\._target_ = 'lightning.pytorch.Trainer' is not a class superdepth builds into"
    with pytest.raises(CheckpointError, match=expected):
        load_module(path)
