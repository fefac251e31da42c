"""The pose probe (experiments/pose_probe.py) on a tiny world: its depth is the world's, a short run learns and
writes a complete JSON, and bad drives or a depth file that is not a safe checkpoint are refused up front."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from superdepth.data.kitti.velodyne import read_depth_png
from superdepth.data.synthetic import ensure_world
from superdepth.tables import pose_probe

# The world's own size is 160x48; training at half of it makes the ground-truth depth a 2x2 min-pool.
WIDTH, HEIGHT = 80, 24
TRAIN, TEST = 3, 4  # 3 depth drives (sequences 00-02), then the long drives: sequences 03 (raw train) and 04


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    return ensure_world(
        tmp_path_factory.mktemp("pose_probe") / "world",
        drives=3,
        frames=4,
        width=160,
        height=48,
        odometry=True,
        odometry_drives=2,
        odometry_frames=40,
        progress=False,
    )


def _argv(world: Path, output: Path, *extra: str) -> list[str]:
    return [
        "--world",
        str(world),
        "--train",
        str(TRAIN),
        "--test",
        str(TEST),
        "--resolution",
        f"{WIDTH}x{HEIGHT}",
        "--workers",
        "0",
        "--output",
        str(output),
        *extra,
    ]


class NotData:
    """Pickled as an object, which a weights-only load must refuse."""


def test_ground_truth_depth_is_the_worlds_depth_min_pooled_to_the_training_size(world):
    folder = pose_probe.find_drive(world / "raw", TRAIN)
    assert folder == "2030_01_01/2030_01_01_drive_0004_sync"
    data = pose_probe.load_triplets(world / "raw", folder, WIDTH, HEIGHT)
    assert len(data) == 38 and data.drives == [(folder, 0, 38)]  # frames 1 .. 38 of 40 are targets
    assert data.depth.shape == (38, 1, HEIGHT, WIDTH) and data.image.dtype == torch.uint8
    # Row 4 is target frame 5: each pixel is the nearest surface of its 2x2 block, sky at the far depth.
    png = torch.from_numpy(read_depth_png(world / "raw" / folder / "proj_depth/groundtruth/image_02/0000000005.png"))
    png = torch.where(png > 0, png, torch.full_like(png, pose_probe.SKY_DEPTH_M))
    for y, x in ((3, 10), (12, 40), (20, 70), (0, 0)):
        assert data.depth[4, 0, y, x] == png[2 * y : 2 * y + 2, 2 * x : 2 * x + 2].min()
    # The true motion is the world's: the car drives forward (camera +z) by 0-1.5 m per frame, so target points
    # come nearer in frame t + 1 (T_target_to_context's z < 0) and recede in frame t - 1.
    to_next, to_previous = data.context_pose[:, 1, 2, 3], data.context_pose[:, 0, 2, 3]
    assert (to_next < 0.05).all() and to_next.min() < -0.5 and (to_previous > -0.05).all()


def test_a_short_run_learns_and_writes_finite_records(world, tmp_path):
    output = tmp_path / "out" / "probe.json"
    # Without the context reversal: it makes the mean motion zero, and 40 steps are too few to learn past that.
    argv = _argv(
        world, output, "--steps", "40", "--eval-every", "20", "--flip", "0.5", "--colour", "0.5", "--reverse", "0"
    )
    assert pose_probe.main(argv) == 0
    assert [p.name for p in output.parent.iterdir()] == ["probe.json"]  # the temporary file was renamed
    result = json.loads(output.read_text())
    records = result["records"]
    assert [r["step"] for r in records] == [20, 40]
    for record in records:
        for split in ("train", "test"):
            scores = record[split]
            assert all(math.isfinite(scores[k]) for k in ("t_err_m", "t_norm_m", "r_err_deg"))
            # A 40-frame drive is shorter than the shortest devkit segment (100 m): no t_rel, and so null.
            drive = next(iter(scores["drives"].values()))
            assert 0 < drive["length_m"] < 100 and scores["t_rel"] is None and drive["t_rel"] is None
    assert records[-1]["train_loss"] < records[0]["train_loss"]
    final = result["final"]["train"]
    assert final["t_err_m"] < 0.5 * final["t_norm_m"]  # measured: 0.14 m of 0.74 m after 40 steps
    baseline = result["constant_velocity"]
    assert baseline["motion"]["speed_m_per_frame"] == pytest.approx(final["t_norm_m"], rel=0.2)
    assert result["arguments"]["steps"] == 40 and result["data"]["test"]["drive"].endswith("drive_0005_sync")


def test_a_missing_drive_is_named(world, tmp_path, caplog):
    output = tmp_path / "probe.json"
    argv = ["--world", str(world), "--train", "3,7", "--test", "4", "--output", str(output)]
    assert pose_probe.main(argv) == 1
    assert "drive 7" in caplog.text and "drive_0008_sync" in caplog.text
    assert not output.exists()
    with pytest.raises(FileNotFoundError, match="no raw/ folder"):
        pose_probe.run(pose_probe.build_parser().parse_args(_argv(world / "raw", output)))


def test_a_depth_file_that_is_not_a_data_checkpoint_is_refused_before_loading(world, tmp_path, caplog):
    unsafe = tmp_path / "unsafe.ckpt"
    torch.save({"state_dict": {}, "model": NotData()}, unsafe)
    assert pose_probe.main(_argv(world, tmp_path / "probe.json", "--depth", str(unsafe))) == 1
    assert "refused" in caplog.text and "could run code" in caplog.text  # superdepth.checkpoint.load_checkpoint
    assert not (tmp_path / "probe.json").exists()
