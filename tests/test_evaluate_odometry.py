"""Odometry evaluation (task=odometry): ground truth scores zero, known drifts score their analytic errors, the
pose net's motions are chained in the right direction, and a real pose-stage checkpoint runs end to end."""

from __future__ import annotations

import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from PIL import Image
from torch import nn

from superdepth.checkpoint import CheckpointError
from superdepth.config import CONF_DIR
from superdepth.data.kitti.odometry import OdometrySequence, read_poses
from superdepth.evaluate_odometry import evaluate_odometry, predict_trajectory, write_kitti_poses
from superdepth.geometry.pose import matrix_to_log_quaternion
from superdepth.metrics.odometry import kitti_odometry_errors, relative_to_first
from superdepth.networks.posenet import PoseOutput

from data_kitti_tree import write_odometry_tree
from run_helpers import tiny_world_overrides, train_pose_one_step, write_tampered_checkpoint

STRAIGHT_FRAMES = 125  # sequence 00: 1 m per frame straight ahead, 124 m
CURVED_FRAMES = 260  # sequence 01: 0.9 m per frame on a circle, 0.01 rad of yaw per frame
CURVED_STEP_M = 0.9
CURVED_YAW = 0.01
TREE_SIZE = (48, 16)  # width, height
KITTI_LENGTHS = (100, 200, 300, 400, 500, 600, 700, 800)


def _yaw(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _chain(steps: list[np.ndarray]) -> np.ndarray:
    poses = [np.eye(4)]
    for step in steps:
        poses.append(poses[-1] @ step)
    return np.stack(poses)


def _step(rotation: np.ndarray, forward_m: float) -> np.ndarray:
    step = np.eye(4)
    step[:3, :3], step[2, 3] = rotation, forward_m
    return step


def _frame_image(frame: int) -> np.ndarray:
    """A constant image that encodes its frame index (red = frame % 256, green = frame // 256)."""
    width, height = TREE_SIZE
    image = np.zeros((height, width, 3), dtype=np.uint8)
    image[..., 0], image[..., 1] = frame % 256, frame // 256
    return image


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """A KITTI odometry tree: 00 straight (train), 01 curved with frame-encoding images (test)."""
    root = write_odometry_tree(tmp_path_factory.mktemp("odometry") / "kitti",
                               {"00": STRAIGHT_FRAMES, "01": CURVED_FRAMES}, *TREE_SIZE)
    curved = _chain([_step(_yaw(CURVED_YAW), CURVED_STEP_M)] * (CURVED_FRAMES - 1))
    write_kitti_poses(root / "poses" / "01.txt", curved)
    for frame in range(CURVED_FRAMES):
        for camera in (2, 3):
            image_path = root / "sequences" / "01" / f"image_{camera}" / f"{frame:06d}.png"
            Image.fromarray(_frame_image(frame)).save(image_path)
    return root


def _eval_cfg(tree: Path, out: Path, *overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("eval", overrides=[
            "task=odometry", "data=kitti_odometry", f"data.root={tree}", "data.train_sequences=[00]",
            "data.test_sequences=[01]", f"output_dir={out}", "progress_bar=false", "num_workers=0", *overrides,
        ])


def test_ground_truth_poses_score_zero_through_the_cli(tree, tmp_path, monkeypatch, capsys):
    from superdepth.evaluate import main

    # The console script's own entry function, in-process (a subprocess would spend seconds importing torch).
    monkeypatch.setattr(sys, "argv", [
        "superdepth-eval", "task=odometry", f"predictions={tree / 'poses'}", "data=kitti_odometry",
        f"data.root={tree}", "data.train_sequences=[00]", "data.test_sequences=[01]", f"output_dir={tmp_path}",
        "progress_bar=false",
    ])
    main()
    assert "test: t_rel 0.0000 r_rel 0.0000 ate 0.0000  (sequences 01)" in capsys.readouterr().out
    written = json.loads((tmp_path / "odometry_metrics.json").read_text())
    for name, frames in (("00", STRAIGHT_FRAMES), ("01", CURVED_FRAMES)):
        entry = written["sequences"][name]
        assert entry["frames"] == frames and entry["num_segments"] > 0
        for key in ("t_rel", "r_rel", "ate"):
            assert entry[key] == pytest.approx(0.0, abs=1e-9), key
        np.testing.assert_allclose(read_poses(tmp_path / "trajectories" / f"{name}.txt"),
                                   relative_to_first(read_poses(tree / "poses" / f"{name}.txt")), atol=1e-12)
    assert written["sequences"]["00"]["role"] == "train" and written["sequences"]["01"]["role"] == "test"
    assert written["averages"]["overall"]["sequences"] == ["00", "01"]
    assert (tmp_path / "plots" / "01.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_known_drifts_score_their_analytic_errors(tree, tmp_path):
    scale, yaw_drift = 1.01, 1e-3
    predictions = tmp_path / "pred"
    write_kitti_poses(predictions / "00.txt", _chain([_step(np.eye(3), scale)] * (STRAIGHT_FRAMES - 1)))
    write_kitti_poses(predictions / "01.txt",
                      _chain([_step(_yaw(CURVED_YAW + yaw_drift), CURVED_STEP_M)] * (CURVED_FRAMES - 1)))
    result = evaluate_odometry(_eval_cfg(tree, tmp_path / "out", f"predictions={predictions}", "plots=false"))

    # Devkit: a segment of length L from `first` ends at the first frame whose path distance exceeds
    # dist[first] + L, and its error is divided by L (not by the longer true segment length).
    straight = [(scale - 1.0) * (length + 1) / length for first in range(0, STRAIGHT_FRAMES, 10)
                for length in KITTI_LENGTHS if first + length + 1 < STRAIGHT_FRAMES]
    assert len(straight) == 3
    entry = result["sequences"]["00"]
    assert entry["t_rel"] == pytest.approx(100.0 * np.mean(straight), rel=1e-9)
    assert entry["r_rel"] == 0.0 and entry["num_segments"] == len(straight)
    ate = (scale - 1.0) * math.sqrt(np.mean(np.arange(STRAIGHT_FRAMES) ** 2.0))  # frame k is off by 0.01 k metres
    assert entry["ate"] == pytest.approx(ate, rel=1e-9)

    curved = []
    for first in range(0, CURVED_FRAMES, 10):
        for length in KITTI_LENGTHS:
            frames = math.floor(length / CURVED_STEP_M) + 1  # frames to the first one beyond L
            if first + frames < CURVED_FRAMES:
                curved.append(frames * yaw_drift / length)
    entry = result["sequences"]["01"]
    assert entry["num_segments"] == len(curved) and {int(k) for k in entry["per_length"]} == {100, 200}
    assert entry["r_rel"] == pytest.approx(math.degrees(np.mean(curved)) * 100.0, rel=1e-7)

    averages = result["averages"]
    assert averages["train"]["t_rel"] == result["sequences"]["00"]["t_rel"]
    assert averages["test"]["r_rel"] == result["sequences"]["01"]["r_rel"]
    assert averages["overall"]["t_rel"] == pytest.approx(np.mean([e["t_rel"] for e in result["sequences"].values()]))
    table = (tmp_path / "out" / "odometry_table.md").read_text().splitlines()
    assert [row.split("|")[1].strip() for row in table[2:]] == ["00", "01", "**Train avg**", "**Test avg**",
                                                                "**Overall avg**"]
    assert f"{result['sequences']['00']['t_rel']:.2f}" in table[2]


class GroundTruthPoseNet(nn.Module):
    """Answers what a perfect pose net would: ``T_target_to_context`` = inv(P_context) @ P_target of camera 2,
    the frames read from images that encode their index."""

    def __init__(self, camera_poses: np.ndarray, offsets: list[int]):
        super().__init__()
        self.anchor = nn.Parameter(torch.zeros(()))  # gives the evaluator a device
        self.num_context = len(offsets)
        self.offsets = offsets
        self.register_buffer("poses", torch.from_numpy(camera_poses))

    @staticmethod
    def _frames(images: torch.Tensor) -> torch.Tensor:
        codes = torch.round(images[..., :2, 0, 0] * 255.0).long()
        return codes[..., 0] + 256 * codes[..., 1]

    def forward(self, target: torch.Tensor, context: torch.Tensor) -> PoseOutput:
        frames, context_frames = self._frames(target), self._frames(context)
        assert torch.equal(context_frames, frames[:, None] + torch.tensor(self.offsets)), "context not in offset order"
        transforms = torch.linalg.inv(self.poses[context_frames]) @ self.poses[frames][:, None]
        return PoseOutput(transforms[..., :3, 3], matrix_to_log_quaternion(transforms[..., :3, :3]), transforms)


@pytest.mark.parametrize("offsets", [[-1, 1], [1], [-1]])
def test_a_perfect_pose_net_reproduces_the_ground_truth_trajectory(tree, offsets):
    sequence = OdometrySequence(tree, "01")
    pose_net = GroundTruthPoseNet(sequence.camera_poses(2), offsets)
    width, height = TREE_SIZE
    pred = predict_trajectory(pose_net, sequence, offsets, height, width, batch_size=64)
    gt = relative_to_first(read_poses(tree / "poses" / "01.txt"))
    np.testing.assert_allclose(pred, gt, atol=1e-9)
    assert kitti_odometry_errors(gt, pred)["t_rel"] < 1e-7


@pytest.fixture(scope="module")
def pose_checkpoint(tmp_path_factory) -> Path:
    return train_pose_one_step(tmp_path_factory.mktemp("pose_run"), odometry_frames=6)


def _world_cfg(checkpoint: Path, out: Path, *overrides: str):
    world = tiny_world_overrides(checkpoint.parents[2] / "world")
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("eval", overrides=[
            "task=odometry", f"checkpoint={checkpoint}", "data=synthetic_odometry", *world,
            "data.world.odometry_frames=6", "data.train_sequences=[03]", "data.test_sequences=[04]",
            "segment_lengths=[1,2]", "segment_step=1", f"output_dir={out}", "progress_bar=false", *overrides,
        ])


def test_a_pose_stage_checkpoint_runs_end_to_end(pose_checkpoint, tmp_path):
    result = evaluate_odometry(_world_cfg(pose_checkpoint, tmp_path))
    written = json.loads((tmp_path / "odometry_metrics.json").read_text())
    assert written == json.loads(json.dumps(result))
    for name, role in (("03", "train"), ("04", "test")):
        entry = written["sequences"][name]
        assert entry["role"] == role and entry["frames"] == 6 and entry["num_segments"] > 0
        assert all(math.isfinite(entry[k]) and entry[k] >= 0 for k in ("t_rel", "r_rel", "ate", "length_m"))
        rows = (tmp_path / "trajectories" / f"{name}.txt").read_text().splitlines()
        values = np.array([row.split() for row in rows], dtype=np.float64)
        assert values.shape == (6, 12) and np.isfinite(values).all()
        np.testing.assert_allclose(values[0], np.eye(4)[:3].ravel(), atol=1e-12)
        with Image.open(tmp_path / "plots" / f"{name}.png") as plot:
            assert plot.format == "PNG" and min(plot.size) > 100
    table = (tmp_path / "odometry_table.md").read_text()
    assert "| 03 | train |" in table and "**Overall avg**" in table


def test_a_stereo_stage_checkpoint_is_refused_with_the_fix(pose_checkpoint, tmp_path):
    checkpoint = torch.load(pose_checkpoint, map_location="cpu", weights_only=True)
    checkpoint["superdepth"]["config"]["model"].update(stage="stereo", pose_net=None, multiview_loss=None)
    checkpoint["state_dict"] = {k: v for k, v in checkpoint["state_dict"].items() if not k.startswith("pose_net.")}
    stereo = tmp_path / "stereo.ckpt"
    torch.save(checkpoint, stereo)
    with pytest.raises(ValueError, match="needs a pose-stage checkpoint.*experiment=paper_pose"):
        evaluate_odometry(_world_cfg(stereo, tmp_path / "out"))


def test_a_tampered_checkpoint_is_refused_without_running_it(tree, tmp_path):
    evil = tmp_path / "evil.ckpt"
    marker = write_tampered_checkpoint(evil)
    with pytest.raises(CheckpointError, match="refused"):
        evaluate_odometry(_eval_cfg(tree, tmp_path / "out", f"checkpoint={evil}"))
    assert not marker.exists()


def test_a_missing_predictions_file_is_named(tree, tmp_path):
    predictions = tmp_path / "pred"
    predictions.mkdir()
    shutil.copy(tree / "poses" / "00.txt", predictions / "00.txt")
    with pytest.raises(FileNotFoundError, match=r"pred/01\.txt"):
        evaluate_odometry(_eval_cfg(tree, tmp_path / "out", f"predictions={predictions}"))


def test_depth_data_is_refused_with_the_fix(tmp_path):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["task=odometry", f"predictions={tmp_path}", "data=synthetic",
                                         f"output_dir={tmp_path / 'out'}"])
    with pytest.raises(ValueError, match="data=kitti_odometry.*data=synthetic_odometry"):
        evaluate_odometry(cfg)
