"""Odometry evaluation (task=odometry): ground truth scores zero, known drifts score their analytic errors, the
pose net's motions are chained in the right direction, the constant-velocity baseline scores its analytic errors,
and a real pose-stage checkpoint runs end to end."""

from __future__ import annotations

import json
import logging
import math
import re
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
from superdepth.errors import ConfigError
from superdepth.evaluation.constant_velocity import constant_velocity_trajectory, mean_motion
from superdepth.evaluation.odometry import evaluate_odometry, predict_trajectory
from superdepth.evaluation.odometry_report import write_kitti_poses
from superdepth.geometry.pose import matrix_to_log_quaternion
from superdepth.metrics.odometry import kitti_odometry_errors, relative_to_first
from superdepth.networks.posenet import PoseOutput

from helpers.kitti_tree import write_odometry_tree
from helpers.runs import tiny_world_overrides, train_pose_one_step, write_tampered_checkpoint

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
    root = write_odometry_tree(
        tmp_path_factory.mktemp("odometry") / "kitti", {"00": STRAIGHT_FRAMES, "01": CURVED_FRAMES}, *TREE_SIZE
    )
    curved = _chain([_step(_yaw(CURVED_YAW), CURVED_STEP_M)] * (CURVED_FRAMES - 1))
    write_kitti_poses(root / "poses" / "01.txt", curved)
    for frame in range(CURVED_FRAMES):
        for camera in (2, 3):
            image_path = root / "sequences" / "01" / f"image_{camera}" / f"{frame:06d}.png"
            Image.fromarray(_frame_image(frame)).save(image_path)
    return root


def _eval_cfg(tree: Path, out: Path, *overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(
            "eval",
            overrides=[
                "task=odometry",
                "data=kitti_odometry",
                f"data.root={tree}",
                "data.train_sequences=[00]",
                "data.test_sequences=[01]",
                f"output_dir={out}",
                "progress_bar=false",
                "num_workers=0",
                *overrides,
            ],
        )


def test_ground_truth_poses_score_zero_through_the_cli(tree, tmp_path, monkeypatch, capsys):
    from superdepth.cli.evaluate import main

    # Hydra's main points the root logger at this test's captured stdout; give the later tests theirs back.
    root_logger = logging.getLogger()
    monkeypatch.setattr(root_logger, "handlers", list(root_logger.handlers))
    monkeypatch.setattr(root_logger, "level", root_logger.level)
    # The console script's own entry function, in-process (a subprocess would spend seconds importing torch).
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "superdepth-eval",
            "task=odometry",
            f"predictions={tree / 'poses'}",
            "data=kitti_odometry",
            f"data.root={tree}",
            "data.train_sequences=[00]",
            "data.test_sequences=[01]",
            f"output_dir={tmp_path}",
            "progress_bar=false",
        ],
    )
    main()
    assert "test: t_rel 0.0000 r_rel 0.0000 ate 0.0000 snippet_ate 0.0000  (sequences 01)" in capsys.readouterr().out
    written = json.loads((tmp_path / "odometry_metrics.json").read_text())
    assert written["protocol"]["snippet_length"] == 5
    for name, frames in (("00", STRAIGHT_FRAMES), ("01", CURVED_FRAMES)):
        entry = written["sequences"][name]
        assert entry["frames"] == frames and entry["num_segments"] > 0
        assert entry["snippet_ate_stats"]["num_snippets"] == frames - 4
        for key in ("t_rel", "r_rel", "ate", "snippet_ate"):
            assert entry[key] == pytest.approx(0.0, abs=1e-9), key
        np.testing.assert_allclose(
            read_poses(tmp_path / "trajectories" / f"{name}.txt"),
            relative_to_first(read_poses(tree / "poses" / f"{name}.txt")),
            atol=1e-12,
        )
    assert written["sequences"]["00"]["role"] == "train" and written["sequences"]["01"]["role"] == "test"
    assert written["averages"]["overall"]["sequences"] == ["00", "01"]
    assert (tmp_path / "plots" / "01.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _sfmlearner_snippet_ate(gt: np.ndarray, pred: np.ndarray, length: int) -> float:
    """SfMLearner's compute_ate over every window, transcribed loop by loop: positions relative to the window's
    first pose, first positions matched, one least-squares scale, sqrt(sum of squared errors) / frames."""
    errors = []
    for first in range(len(gt) - length + 1):
        g = (np.linalg.inv(gt[first]) @ gt[first : first + length])[:, :3, 3]
        q = (np.linalg.inv(pred[first]) @ pred[first : first + length])[:, :3, 3]
        q = q + (g[0] - q[0])
        scale = np.sum(g * q) / np.sum(q**2)
        errors.append(np.sqrt(np.sum((q * scale - g) ** 2)) / length)
    return float(np.mean(errors))


def test_known_drifts_score_their_analytic_errors(tree, tmp_path):
    scale, yaw_drift = 1.01, 1e-3
    predictions = tmp_path / "pred"
    write_kitti_poses(predictions / "00.txt", _chain([_step(np.eye(3), scale)] * (STRAIGHT_FRAMES - 1)))
    write_kitti_poses(
        predictions / "01.txt", _chain([_step(_yaw(CURVED_YAW + yaw_drift), CURVED_STEP_M)] * (CURVED_FRAMES - 1))
    )
    result = evaluate_odometry(_eval_cfg(tree, tmp_path / "out", f"predictions={predictions}", "plots=false"))

    # Devkit: a segment of length L from `first` ends at the first frame whose path distance exceeds
    # dist[first] + L, and its error is divided by L (not by the longer true segment length).
    straight = [
        (scale - 1.0) * (length + 1) / length
        for first in range(0, STRAIGHT_FRAMES, 10)
        for length in KITTI_LENGTHS
        if first + length + 1 < STRAIGHT_FRAMES
    ]
    assert len(straight) == 3
    entry = result["sequences"]["00"]
    assert entry["t_rel"] == pytest.approx(100.0 * np.mean(straight), rel=1e-9)
    assert entry["r_rel"] == 0.0 and entry["num_segments"] == len(straight)
    ate = (scale - 1.0) * math.sqrt(np.mean(np.arange(STRAIGHT_FRAMES) ** 2.0))  # frame k is off by 0.01 k metres
    assert entry["ate"] == pytest.approx(ate, rel=1e-9)
    assert entry["snippet_ate"] == pytest.approx(0.0, abs=1e-12)  # each window fits its own scale: 1 / 1.01

    curved = []
    for first in range(0, CURVED_FRAMES, 10):
        for length in KITTI_LENGTHS:
            frames = math.floor(length / CURVED_STEP_M) + 1  # frames to the first one beyond L
            if first + frames < CURVED_FRAMES:
                curved.append(frames * yaw_drift / length)
    entry = result["sequences"]["01"]
    assert entry["num_segments"] == len(curved) and {int(k) for k in entry["per_length"]} == {100, 200}
    assert entry["r_rel"] == pytest.approx(math.degrees(np.mean(curved)) * 100.0, rel=1e-7)
    gt_curved = relative_to_first(read_poses(tree / "poses" / "01.txt"))
    pred_curved = relative_to_first(read_poses(predictions / "01.txt"))
    assert entry["snippet_ate"] > 1e-4
    assert entry["snippet_ate"] == pytest.approx(_sfmlearner_snippet_ate(gt_curved, pred_curved, 5), rel=1e-9)

    averages = result["averages"]
    assert averages["train"]["t_rel"] == result["sequences"]["00"]["t_rel"]
    assert averages["test"]["r_rel"] == result["sequences"]["01"]["r_rel"]
    assert averages["overall"]["t_rel"] == pytest.approx(np.mean([e["t_rel"] for e in result["sequences"].values()]))
    table = (tmp_path / "out" / "odometry_table.md").read_text().split("\n\n")[0].splitlines()
    assert [row.split("|")[1].strip() for row in table[2:]] == [
        "00",
        "01",
        "**Train avg**",
        "**Test avg**",
        "**Overall avg**",
    ]
    assert f"{result['sequences']['00']['t_rel']:.2f}" in table[2]
    # The model's columns, then the constant-velocity baseline's (the mean motion of train sequence 00).
    assert table[0] == (
        "| Seq | split | model t_rel (%) | model r_rel (°/100 m) | model ATE (m) | model snippet ATE (m) "
        "| const. vel. t_rel (%) | const. vel. r_rel (°/100 m) | const. vel. ATE (m) | const. vel. snippet ATE (m) |"
    )
    baseline = result["baselines"]["constant_velocity"]["sequences"]["00"]
    assert table[2].split(" | ")[6:] == [f"{baseline[k]:.2f}" for k in ("t_rel", "r_rel", "ate")] + [
        f"{baseline['snippet_ate']:.2f} |"
    ]
    notes = (tmp_path / "out" / "odometry_table.md").read_text()
    assert "every window of 5 consecutive frames" in notes


# The constant-velocity baseline.
CONSTANT_FRAMES = {"00": 150, "01": 231}  # both 0.9 m and 0.01 rad of yaw per frame: 00 train, 01 test
STOP_AND_GO_FRAMES = 231  # sequence 02: 2 m, 0 m, 2 m, 0 m, ... straight ahead (230 m)
WRONG_SPEED_M = 1.5  # sequence 03: 1.5 m per frame straight ahead, the baseline's speed for 02


@pytest.fixture(scope="module")
def motion_tree(tmp_path_factory) -> Path:
    """Sequences 00, 01 at the same constant velocity on a circle, 02 stop-and-go, 03 at a constant 1.5 m / frame."""
    root = write_odometry_tree(
        tmp_path_factory.mktemp("motion") / "kitti", {**CONSTANT_FRAMES, "02": STOP_AND_GO_FRAMES, "03": 40}, *TREE_SIZE
    )
    for name, frames in CONSTANT_FRAMES.items():
        write_kitti_poses(
            root / "poses" / f"{name}.txt", _chain([_step(_yaw(CURVED_YAW), CURVED_STEP_M)] * (frames - 1))
        )
    stop_and_go = [_step(np.eye(3), 2.0 if k % 2 == 0 else 0.0) for k in range(STOP_AND_GO_FRAMES - 1)]
    write_kitti_poses(root / "poses" / "02.txt", _chain(stop_and_go))
    write_kitti_poses(root / "poses" / "03.txt", _chain([_step(np.eye(3), WRONG_SPEED_M)] * 39))
    return root


def _baseline_cfg(tree: Path, out: Path, train: str, test: str, *overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(
            "eval",
            overrides=[
                "task=odometry",
                "data=kitti_odometry",
                f"data.root={tree}",
                f"data.train_sequences={train}",
                f"data.test_sequences={test}",
                f"predictions={tree / 'poses'}",
                f"output_dir={out}",
                "progress_bar=false",
                "plots=false",
                *overrides,
            ],
        )


def test_the_mean_motion_has_the_mean_translation_and_the_mean_rotation():
    steps = np.stack([_step(_yaw(0.01), 1.0), _step(_yaw(0.03), 2.0)])
    steps[1, 0, 3] = 0.5
    motion = mean_motion(steps)
    np.testing.assert_allclose(motion[:3, 3], [0.25, 0.0, 1.5], atol=1e-15)
    np.testing.assert_allclose(motion[:3, :3], _yaw(0.02), atol=1e-15)  # same axis: the mean angle
    tilted = np.stack([_step(_yaw(0.2), 1.0), _step(np.array([[1, 0, 0], [0, 0.96, -0.28], [0, 0.28, 0.96]]), 1.0)])
    rotation = mean_motion(tilted)[:3, :3]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(constant_velocity_trajectory(motion, 3)[2], motion @ motion, atol=1e-15)


def test_the_baseline_of_a_constant_velocity_drive_is_exact(motion_tree, tmp_path):
    result = evaluate_odometry(_baseline_cfg(motion_tree, tmp_path, "[00]", "[01]"))
    baseline = result["baselines"]["constant_velocity"]
    motion = baseline["motion"]
    assert motion["train_sequences"] == ["00"] and motion["steps"] == CONSTANT_FRAMES["00"] - 1
    np.testing.assert_allclose(motion["translation_m"], [0.0, 0.0, CURVED_STEP_M], atol=1e-9)
    assert motion["rotation_angle_deg"] == pytest.approx(math.degrees(CURVED_YAW), rel=1e-6)
    np.testing.assert_allclose(np.abs(motion["rotation_axis"]), [0.0, 1.0, 0.0], atol=1e-9)
    entry = baseline["sequences"]["01"]
    assert entry["role"] == "test" and entry["num_segments"] > 0
    assert entry["t_rel"] < 1e-7 and entry["ate"] < 1e-9
    # r_rel's floor: the devkit's arccos((trace - 1) / 2) turns float64 round-off of 1e-16 into 1e-8 rad.
    assert entry["r_rel"] < 1e-5
    assert baseline["averages"]["test"]["sequences"] == ["01"] and result["baselines_skipped"] == {}
    np.testing.assert_allclose(
        read_poses(tmp_path / "baselines" / "constant_velocity" / "01.txt"),
        relative_to_first(read_poses(motion_tree / "poses" / "01.txt")),
        atol=1e-9,
    )
    assert (
        json.loads((tmp_path / "odometry_metrics.json").read_text())["baselines"]["constant_velocity"]["motion"][
            "steps"
        ]
        == CONSTANT_FRAMES["00"] - 1
    )


def test_the_baseline_of_a_stop_and_go_drive_at_a_wrong_speed_scores_the_devkit_error(motion_tree, tmp_path):
    result = evaluate_odometry(_baseline_cfg(motion_tree, tmp_path, "[03]", "[02]"))
    entry = result["baselines"]["constant_velocity"]["sequences"]["02"]
    # From an even frame (every start: step 10), the first frame beyond L (even) metres is L + 1 frames later,
    # at L + 2 m; the baseline has gone (L + 1) * 1.5 m, and the devkit divides the difference by L.
    errors = [
        abs(WRONG_SPEED_M * (length + 1) - (length + 2)) / length
        for first in range(0, STOP_AND_GO_FRAMES, 10)
        for length in KITTI_LENGTHS
        if first + length + 1 < STOP_AND_GO_FRAMES
    ]
    assert entry["num_segments"] == len(errors) == 13 + 3
    assert entry["t_rel"] == pytest.approx(100.0 * np.mean(errors), rel=1e-9)
    assert entry["r_rel"] == pytest.approx(0.0, abs=1e-9)
    frames = np.arange(STOP_AND_GO_FRAMES)
    assert entry["ate"] == pytest.approx(math.sqrt(np.mean((WRONG_SPEED_M * frames - 2 * np.ceil(frames / 2)) ** 2)))
    assert result["sequences"]["02"]["t_rel"] == pytest.approx(0.0, abs=1e-9)  # the model column: the truth
    table = (tmp_path / "odometry_table.md").read_text()
    row = f"| 02 | test | 0.00 | 0.00 | 0.00 | 0.00 | {entry['t_rel']:.2f} | 0.00 | {entry['ate']:.2f} | "
    assert row + f"{entry['snippet_ate']:.2f} |" in table
    # Every window of the stop-and-go drive covers 4 m in two 2 m jumps (2 0 2 0 or 0 2 0 2); the baseline moves
    # in four equal steps, a shape that no scale matches.
    assert entry["snippet_ate"] > 0.1
    assert "train sequence(s) 03 (39 steps: 1.500 m and 0.000° per frame)" in table


@pytest.mark.parametrize("train, reason", [("[]", "no train_sequences"), ("[05]", r"no .*/poses/XX\.txt for 05")])
def test_no_train_poses_skip_the_baseline_with_the_reason(motion_tree, tmp_path, train, reason):
    # Train sequence 05 (no folder, no poses) is not scored itself: sequences=[01].
    result = evaluate_odometry(_baseline_cfg(motion_tree, tmp_path, train, "[01]", "sequences=[01]"))
    written = json.loads((tmp_path / "odometry_metrics.json").read_text())
    assert written["baselines"] == {"constant_velocity": None}
    assert re.search(reason, written["baselines_skipped"]["constant_velocity"])
    assert result["sequences"]["01"]["t_rel"] == pytest.approx(0.0, abs=1e-9)  # the model is still scored
    table = (tmp_path / "odometry_table.md").read_text()
    assert "const. vel. t_rel" not in table and "Constant-velocity baseline: skipped (" in table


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
        return compose(
            "eval",
            overrides=[
                "task=odometry",
                f"checkpoint={checkpoint}",
                "data=synthetic_odometry",
                *world,
                "data.world.odometry_frames=6",
                "data.train_sequences=[03]",
                "data.test_sequences=[04]",
                "segment_lengths=[1,2]",
                "segment_step=1",
                f"output_dir={out}",
                "progress_bar=false",
                *overrides,
            ],
        )


def test_a_pose_stage_checkpoint_runs_end_to_end(pose_checkpoint, tmp_path):
    result = evaluate_odometry(_world_cfg(pose_checkpoint, tmp_path))
    written = json.loads((tmp_path / "odometry_metrics.json").read_text())
    assert written == json.loads(json.dumps(result))
    for name, role in (("03", "train"), ("04", "test")):
        entry = written["sequences"][name]
        assert entry["role"] == role and entry["frames"] == 6 and entry["num_segments"] > 0
        assert all(
            math.isfinite(entry[k]) and entry[k] >= 0 for k in ("t_rel", "r_rel", "ate", "snippet_ate", "length_m")
        )
        assert entry["snippet_ate_stats"]["num_snippets"] == 2  # frames 0-4 and 1-5
        rows = (tmp_path / "trajectories" / f"{name}.txt").read_text().splitlines()
        values = np.array([row.split() for row in rows], dtype=np.float64)
        assert values.shape == (6, 12) and np.isfinite(values).all()
        np.testing.assert_allclose(values[0], np.eye(4)[:3].ravel(), atol=1e-12)
        with Image.open(tmp_path / "plots" / f"{name}.png") as plot:
            assert plot.format == "PNG" and min(plot.size) > 100
    # The constant-velocity baseline beside the model: the mean motion of train sequence 03's 5 steps.
    baseline = written["baselines"]["constant_velocity"]
    assert baseline["motion"]["train_sequences"] == ["03"] and baseline["motion"]["steps"] == 5
    assert set(baseline["sequences"]) == {"03", "04"} and baseline["sequences"]["04"]["role"] == "test"
    assert all(math.isfinite(baseline["averages"]["overall"][k]) for k in ("t_rel", "r_rel", "ate", "snippet_ate"))
    assert len((tmp_path / "baselines" / "constant_velocity" / "04.txt").read_text().splitlines()) == 6
    table = (tmp_path / "odometry_table.md").read_text()
    assert "| 03 | train |" in table and "**Overall avg**" in table and "const. vel. t_rel (%)" in table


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


def test_a_sequence_shorter_than_a_snippet_has_no_snippet_ate(tree, tmp_path, caplog):
    # 00 has 125 frames, 01 260: windows of 200 frames fit 01 only.
    with caplog.at_level(logging.WARNING, logger="superdepth.evaluation.odometry"):
        result = evaluate_odometry(
            _eval_cfg(tree, tmp_path, f"predictions={tree / 'poses'}", "plots=false", "snippet_length=200")
        )
    assert "sequence 00: 125 frames, fewer than snippet_length=200; no snippet ATE" in caplog.text
    assert result["sequences"]["00"]["snippet_ate"] is None and result["sequences"]["00"]["snippet_ate_stats"] is None
    assert result["sequences"]["01"]["snippet_ate_stats"]["num_snippets"] == CURVED_FRAMES - 199
    # The averages skip the sequence without one, as they skip a t_rel of None.
    assert result["averages"]["overall"]["snippet_ate"] == result["sequences"]["01"]["snippet_ate"]


def test_snippet_length_null_turns_the_snippet_ate_off(tree, tmp_path):
    result = evaluate_odometry(
        _eval_cfg(tree, tmp_path, f"predictions={tree / 'poses'}", "plots=false", "snippet_length=null")
    )
    assert result["protocol"]["snippet_length"] is None
    assert all(entry["snippet_ate"] is None for entry in result["sequences"].values())
    table = (tmp_path / "odometry_table.md").read_text()
    assert "| 00 | train | 0.00 | 0.00 | 0.00 | – |" in table and "not computed (snippet_length=null)" in table


@pytest.mark.parametrize("value", ["1", "true", "2.5", "five"])
def test_a_bad_snippet_length_is_refused_with_the_key(tree, tmp_path, value):
    cfg = _eval_cfg(tree, tmp_path / "out", f"predictions={tree / 'poses'}", f"snippet_length={value}")
    with pytest.raises(ConfigError, match=r"snippet_length=.*an integer >= 2"):
        evaluate_odometry(cfg)
    assert not (tmp_path / "out").exists()


def test_a_missing_predictions_file_is_named(tree, tmp_path):
    predictions = tmp_path / "pred"
    predictions.mkdir()
    shutil.copy(tree / "poses" / "00.txt", predictions / "00.txt")
    with pytest.raises(ConfigError, match=r"pred/01\.txt"):
        evaluate_odometry(_eval_cfg(tree, tmp_path / "out", f"predictions={predictions}"))


def test_depth_data_is_refused_with_the_fix(tmp_path):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(
            "eval",
            overrides=["task=odometry", f"predictions={tmp_path}", "data=synthetic", f"output_dir={tmp_path / 'out'}"],
        )
    with pytest.raises(ValueError, match="data=kitti_odometry.*data=synthetic_odometry"):
        evaluate_odometry(cfg)
