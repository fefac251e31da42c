"""Prediction on a real photograph that scikit-image ships, and on folders with an unreadable file."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from run_helpers import train_one_step, write_tampered_checkpoint


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    return train_one_step(tmp_path_factory.mktemp("predict"))


@pytest.fixture(scope="module")
def photos(tmp_path_factory) -> Path:
    from skimage import data

    folder = tmp_path_factory.mktemp("photos")
    Image.fromarray(data.chelsea()).save(folder / "chelsea.jpg", quality=95)
    Image.fromarray(data.astronaut()).save(folder / "astronaut.png")
    (folder / "broken.png").write_bytes(b"this is not a png")
    return folder


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "superdepth.predict", *args], capture_output=True, text=True,
                          timeout=300)


def test_checkpoint_records_the_training_calibration(checkpoint):
    saved = torch.load(checkpoint, map_location="cpu", weights_only=True)
    focal_over_width, baseline = saved["state_dict"]["calibration"].tolist()
    # The synthetic rig: KITTI's 721.5 px at 1242 wide, scaled with the image; baseline 0.54 m.
    assert focal_over_width == pytest.approx(721.5377 / 1242, rel=1e-3)
    assert baseline == pytest.approx(0.54, rel=1e-4)


def test_predict_on_photographs_writes_png_and_metric_depth(checkpoint, photos, tmp_path):
    result = _cli(f"checkpoint={checkpoint}", f"input={photos}", f"output_dir={tmp_path}", "progress_bar=false",
                  "point_cloud=true", "batch_size=2")
    # The broken file is refused by name, the two photographs are still written, and the exit status says so.
    assert result.returncode == 1
    assert "broken.png" in result.stderr and "unreadable" in result.stderr
    for name, shape in (("chelsea", (300, 451)), ("astronaut", (512, 512))):
        with Image.open(tmp_path / f"{name}_disp.png") as png:
            assert png.size == (shape[1], shape[0]) and png.mode == "RGB"
        depth = np.load(tmp_path / f"{name}_depth.npy")
        assert depth.shape == shape and depth.dtype == np.float32
        assert np.isfinite(depth).all() and (depth > 0).all()
        header = (tmp_path / f"{name}.ply").read_bytes()[:200]
        assert header.startswith(b"ply\nformat binary_little_endian") and f"element vertex {shape[0] * shape[1]}".encode() in header
    assert not (tmp_path / "broken_disp.png").exists()


def test_given_calibration_scales_depth_and_glob_input(checkpoint, photos, tmp_path):
    base = [f"checkpoint={checkpoint}", f"input={photos}/*.jpg", "progress_bar=false"]
    assert _cli(*base, f"output_dir={tmp_path / 'a'}").returncode == 0
    assert _cli(*base, f"output_dir={tmp_path / 'b'}", "baseline_m=1.08").returncode == 0
    a, b = (np.load(tmp_path / d / "chelsea_depth.npy") for d in ("a", "b"))
    np.testing.assert_allclose(b, 2.0 * a, rtol=1e-5)  # depth is linear in the baseline
    assert not (tmp_path / "a" / "astronaut_disp.png").exists()  # the glob took only the .jpg


def test_missing_input_is_named(checkpoint, tmp_path):
    result = _cli(f"checkpoint={checkpoint}", f"input={tmp_path}/nothing_here", f"output_dir={tmp_path}")
    assert result.returncode != 0 and "nothing_here" in result.stderr


def test_predict_refuses_a_tampered_checkpoint_without_running_it(photos, tmp_path):
    evil = tmp_path / "evil.ckpt"
    marker = write_tampered_checkpoint(evil)
    result = _cli(f"checkpoint={evil}", f"input={photos}", f"output_dir={tmp_path / 'out'}")
    assert result.returncode != 0 and "refused" in result.stderr
    assert not marker.exists()
