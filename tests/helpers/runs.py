"""Shared pieces of the entry-point tests: a tiny training run's overrides, a real checkpoint, a tampered one."""

from __future__ import annotations

from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from superdepth.config import CONF_DIR


def tiny_world_overrides(world_root: Path | None, drives: int = 3, frames: int = 4) -> list[str]:
    """Hydra overrides for the synthetic world at 160x48, rendered into ``world_root`` (``None``: the caller
    gives ``data.world_root``), loaded in-process."""
    root = [f"data.world_root={world_root}"] if world_root is not None else []
    return root + [
        f"data.world.drives={drives}",
        f"data.world.frames={frames}",
        "data.world.width=160",
        "data.world.height=48",
        "data.world.workers=1",
        "data.world.progress=false",
        "data.num_workers=0",
    ]


# A slim model at 128x64 for one step: the checkpoint is real, training it takes seconds.
ONE_STEP = [
    "resolution=128x64",
    "data.batch_size=2",
    "trainer.max_steps=1",
    "trainer.max_epochs=-1",
    "progress_bar=false",
    "report_baseline=false",
    "model.depth_net.width_multiplier=0.25",
]


def compose_train(overrides: list[str]):
    """conf/train.yaml composed with ``overrides``, outside a Hydra app."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=overrides)


def _train(root: Path, overrides: list[str]) -> Path:
    from superdepth.train import run

    run(compose_train(overrides), run_dir=root / "run")
    return root / "run" / "checkpoints" / "last.ckpt"


def train_one_step(root: Path) -> Path:
    """A one-step training run of a slim model at 128x64 on a tiny world; returns its last.ckpt."""
    return _train(root, [*tiny_world_overrides(root / "world"), *ONE_STEP])


def write_tampered_checkpoint(path: Path) -> Path:
    """A checkpoint whose unpickling would create a marker file (i.e. run code); returns the marker's path."""
    marker = path.with_name(path.stem + "_payload_ran")

    class RunsCodeOnLoad:
        def __reduce__(self):
            return (Path.touch, (marker,))

    torch.save({"state_dict": {}, "superdepth": {"config": {}}, "payload": RunsCodeOnLoad()}, path)
    return marker


def train_pose_one_step(root: Path, odometry_frames: int = 6) -> Path:
    """A one-step pose-stage run (experiment=paper_pose, from scratch) of a slim model at 128x64 on a tiny world
    rendered with its odometry drives into ``root / "world"``; returns its last.ckpt.

    It trains on the world's raw layout (whose splits carry depth ground truth for validation and test); the
    world's ``odometry/`` folder then holds the same drives as odometry sequences for ``task=odometry``."""
    return _train(
        root,
        [
            "experiment=paper_pose",
            "init_from=null",
            "data=synthetic",
            "trainer=cpu",
            *tiny_world_overrides(root / "world"),
            "data.world.odometry=true",
            f"data.world.odometry_frames={odometry_frames}",
            *ONE_STEP,
        ],
    )


def code_payload(marker: Path) -> dict:
    """A config node that, if Hydra instantiated it, would create ``marker`` (a copy of this file)."""
    return {"_target_": "shutil.copyfile", "_args_": [__file__, str(marker)]}


# Where a payload can hide in a checkpoint's stored config, and the key path the refusal must name.
PAYLOAD_PLACES = {
    "nested": ("model.stereo_loss.alpha", lambda cfg, node: cfg["model"]["stereo_loss"].__setitem__("alpha", node)),
    "in a list": (
        "model.metrics.extra[1]",
        lambda cfg, node: cfg["model"].setdefault("metrics", {}).__setitem__("extra", [1, node]),
    ),
    "via _args_": ("model._args_[0]", lambda cfg, node: cfg["model"].__setitem__("_args_", [node])),
    "via _partial_": (
        "model.optimizer.lr",
        lambda cfg, node: cfg["model"]["optimizer"].__setitem__("lr", {**node, "_partial_": True}),
    ),
    "in the data config": ("data.root", lambda cfg, node: cfg["data"].__setitem__("root", node)),
}


def write_config_payload_checkpoint(real: Path, path: Path, place: str) -> tuple[Path, str]:
    """A copy of the real checkpoint ``real`` whose stored run config carries a code payload at ``place`` (a key
    of PAYLOAD_PLACES); returns (the marker file the payload would create, the key path to be named)."""
    marker = path.with_name(path.stem + "_payload_ran")
    key_path, put = PAYLOAD_PLACES[place]
    checkpoint = torch.load(real, map_location="cpu", weights_only=True)
    put(checkpoint["superdepth"]["config"], code_payload(marker))
    torch.save(checkpoint, path)
    return marker, key_path + "._target_"
