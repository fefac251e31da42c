"""Prediction on a real photograph that scikit-image ships, on a short video of it, and on unreadable files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from superdepth.io.video import VideoDecodeError, VideoReader
from superdepth.predict import predict

from helpers.runs import write_tampered_checkpoint


@pytest.fixture(scope="module")
def checkpoint(one_step_checkpoint) -> Path:
    return one_step_checkpoint


@pytest.fixture(scope="module")
def photos(tmp_path_factory) -> Path:
    from skimage import data

    folder = tmp_path_factory.mktemp("photos")
    Image.fromarray(data.chelsea()).save(folder / "chelsea.jpg", quality=95)
    Image.fromarray(data.astronaut()).save(folder / "astronaut.png")
    (folder / "broken.png").write_bytes(b"this is not a png")
    (folder / "corrupt.mp4").write_bytes(np.random.default_rng(0).bytes(4096))  # a video suffix, random bytes
    return folder


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "superdepth.predict", *args], capture_output=True, text=True, timeout=300, cwd=cwd
    )


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    """The single line a user error prints: exit status 2, no traceback."""
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("superdepth-predict: error: "), result.stderr
    return lines[0]


@pytest.fixture(scope="module")
def same_stems(tmp_path_factory) -> Path:
    """``pair/a/frame.png`` and ``pair/b/frame.png`` (different pictures), and ``side/frame.png`` next to
    ``side/frame.jpg``."""
    root = tmp_path_factory.mktemp("same_stems")
    for folder, value in (("pair/a", 30), ("pair/b", 220), ("side", 120)):
        (root / folder).mkdir(parents=True)
        rgb = np.full((32, 48, 3), value, dtype=np.uint8)
        rgb[:, :24] //= 2
        Image.fromarray(rgb).save(root / folder / "frame.png")
    Image.fromarray(np.zeros((32, 48, 3), dtype=np.uint8)).save(root / "side" / "frame.jpg")
    return root


def test_checkpoint_records_the_training_calibration(checkpoint):
    saved = torch.load(checkpoint, map_location="cpu", weights_only=True)
    focal_over_width, baseline = saved["state_dict"]["calibration"].tolist()
    # The synthetic rig: KITTI's 721.5 px at 1242 wide, scaled with the image; baseline 0.54 m.
    assert focal_over_width == pytest.approx(721.5377 / 1242, rel=1e-3)
    assert baseline == pytest.approx(0.54, rel=1e-4)


def test_predict_on_photographs_writes_png_and_metric_depth(checkpoint, photos, tmp_path):
    result = _cli(
        f"checkpoint={checkpoint}",
        f"input={photos}",
        f"output_dir={tmp_path}",
        "progress_bar=false",
        "point_cloud=true",
        "batch_size=2",
    )
    # The broken file is refused by name, the two photographs are still written, and the exit status says so.
    assert result.returncode == 1
    assert "broken.png" in result.stderr and "unreadable" in result.stderr
    assert "corrupt.mp4" in result.stderr and "unreadable video" in result.stderr
    for name, shape in (("chelsea", (300, 451)), ("astronaut", (512, 512))):
        with Image.open(tmp_path / f"{name}_disp.png") as png:
            assert png.size == (shape[1], shape[0]) and png.mode == "RGB"
        depth = np.load(tmp_path / f"{name}_depth.npy")
        assert depth.shape == shape and depth.dtype == np.float32
        assert np.isfinite(depth).all() and (depth > 0).all()
        header = (tmp_path / f"{name}.ply").read_bytes()[:200]
        assert (
            header.startswith(b"ply\nformat binary_little_endian")
            and f"element vertex {shape[0] * shape[1]}".encode() in header
        )
    assert not (tmp_path / "broken_disp.png").exists()
    assert not (tmp_path / "corrupt").exists()


def test_given_calibration_scales_depth_and_glob_input(checkpoint, photos, tmp_path):
    base = [f"checkpoint={checkpoint}", f"input={photos}/*.jpg", "progress_bar=false"]
    assert _cli(*base, f"output_dir={tmp_path / 'a'}").returncode == 0
    assert _cli(*base, f"output_dir={tmp_path / 'b'}", "baseline_m=1.08").returncode == 0
    a, b = (np.load(tmp_path / d / "chelsea_depth.npy") for d in ("a", "b"))
    np.testing.assert_allclose(b, 2.0 * a, rtol=1e-5)  # depth is linear in the baseline
    assert not (tmp_path / "a" / "astronaut_disp.png").exists()  # the glob took only the .jpg


def test_same_stem_in_two_folders_gives_two_outputs(checkpoint, same_stems, tmp_path):
    out = tmp_path / "out"
    result = _predict(checkpoint, f"input={same_stems}/pair/*/frame.png", f"output_dir={out}")
    assert result["failed"] == {}
    # The paths below the glob's base are kept, so neither overwrites the other and the count is what exists.
    written = sorted(Path(p).relative_to(out).as_posix() for p in result["written"])
    assert written == ["a/frame_depth.npy", "a/frame_disp.png", "b/frame_depth.npy", "b/frame_disp.png"]
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != "predict.log")
    assert on_disk == written
    assert not np.array_equal(np.load(out / "a" / "frame_depth.npy"), np.load(out / "b" / "frame_depth.npy"))


def test_output_names_keep_the_paths_below_the_folder_or_glob_base(same_stems, tmp_path):
    from superdepth.errors import ConfigError
    from superdepth.predict import collect_inputs, output_prefixes

    def names(spec: str) -> list[str]:
        prefixes = output_prefixes(spec, collect_inputs(spec), tmp_path)
        return sorted(p.relative_to(tmp_path).as_posix() for p in prefixes.values())

    assert names(f"{same_stems}/pair/*/frame.png") == ["a/frame", "b/frame"]
    assert names(f"{same_stems}/pair/a/../*/frame.png") == ["a/frame", "b/frame"]  # the base is pair/a/.. = pair
    assert names(f"{same_stems}/pair/a/frame.png") == ["frame"]
    assert names(f"{same_stems}/pair/b") == ["frame"]
    with pytest.raises(ConfigError, match="frame.jpg and .*frame.png"):
        names(f"{same_stems}/side/frame.*")


def test_outputs_that_would_overwrite_an_input_are_refused_before_anything_is_written(checkpoint, tmp_path):
    # output_dir = the input folder, which holds x.png and a file named as x.png's colour map: the run would
    # overwrite that input, and the next run would predict its own outputs.
    folder = tmp_path / "shots"
    folder.mkdir()
    pixels = np.zeros((24, 48, 3), np.uint8)
    for name in ("x.png", "x_disp.png"):
        Image.fromarray(pixels).save(folder / name)
    before = (folder / "x_disp.png").read_bytes()
    line = _one_error_line(_cli(f"checkpoint={checkpoint}", f"input={folder}", f"output_dir={folder}", cwd=tmp_path))
    assert f"{folder / 'x_disp.png'} is an input and also where the outputs of {folder / 'x.png'} go" in line
    assert (folder / "x_disp.png").read_bytes() == before
    assert sorted(p.name for p in folder.iterdir()) == ["x.png", "x_disp.png"]
    # The same folder written elsewhere is fine; a video's frame folder holding an input is refused too.
    from superdepth.errors import ConfigError
    from superdepth.predict import collect_inputs, output_prefixes

    assert len(output_prefixes(str(folder), collect_inputs(str(folder)), tmp_path / "out")) == 2
    (folder / "drive.mp4").write_bytes(b"")
    (folder / "drive").mkdir()
    Image.fromarray(pixels).save(folder / "drive" / "drive_000000_disp.png")
    with pytest.raises(ConfigError, match=r"drive_000000_disp\.png is an input inside .*drive, the folder the frames"):
        output_prefixes(
            f"{folder}/**/*.png", [folder / "drive.mp4", folder / "drive" / "drive_000000_disp.png"], folder
        )


def test_same_stem_side_by_side_is_refused_before_anything_is_written(checkpoint, same_stems, tmp_path):
    out = tmp_path / "out"
    line = _one_error_line(
        _cli(f"checkpoint={checkpoint}", f"input={same_stems / 'side'}", f"output_dir={out}", cwd=tmp_path)
    )
    assert "input=" in line
    assert str(same_stems / "side" / "frame.png") in line and str(same_stems / "side" / "frame.jpg") in line
    assert not out.exists() and not (tmp_path / "predict.log").exists()


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        pytest.param(["checkpoint={tmp}/nope.ckpt"], "checkpoint=", id="missing-checkpoint"),
        pytest.param(["checkpoint=null"], "checkpoint=", id="no-checkpoint"),
        pytest.param(["input={tmp}/nothing_here"], "input={tmp}/nothing_here", id="missing-input"),
        pytest.param(["input={tmp}/*.gif"], "input={tmp}/*.gif", id="pattern-matches-nothing"),
        pytest.param(["output_dir={tmp}/a_file"], "output_dir={tmp}/a_file", id="output-dir-is-a-file"),
        pytest.param(["every_n_frames=0"], "every_n_frames=0", id="every-n-frames-zero"),
        pytest.param(["max_frames=-3"], "max_frames=-3", id="max-frames-negative"),
        pytest.param(["disp_range=[0.3,0.1]"], "disp_range=", id="disp-range-reversed"),
        pytest.param(["precision=16"], "precision=16", id="precision-unknown"),
    ],
)
def test_user_errors_are_one_line_and_create_nothing(checkpoint, same_stems, tmp_path, overrides, key):
    (tmp_path / "a_file").write_text("not a folder")
    out = tmp_path / "out"
    args = {
        "checkpoint": f"checkpoint={checkpoint}",
        "input": f"input={same_stems / 'pair' / 'a'}",
        "output_dir": f"output_dir={out}",
    }
    for override in overrides:
        args[override.split("=")[0]] = override.format(tmp=tmp_path)
    line = _one_error_line(_cli(*args.values(), "progress_bar=false", cwd=tmp_path))
    assert key.format(tmp=tmp_path) in line
    assert not out.exists() and not (tmp_path / "predict.log").exists()


def test_predict_refuses_a_tampered_checkpoint_without_running_it(photos, tmp_path):
    evil = tmp_path / "evil.ckpt"
    marker = write_tampered_checkpoint(evil)
    result = _cli(f"checkpoint={evil}", f"input={photos}", f"output_dir={tmp_path / 'out'}", cwd=tmp_path)
    assert "refused" in _one_error_line(result)
    assert not marker.exists()
    assert not (tmp_path / "out").exists()  # the checkpoint is loaded before the output folder is made


# --- video input -------------------------------------------------------------------------------------------

CLIP_FRAMES, CLIP_HEIGHT, CLIP_WIDTH, CLIP_FPS = 5, 48, 64, 10


def _write_clip(path: Path, faststart: bool = False) -> None:
    """Five 64x48 frames of the cat, panned 6 px per frame, mpeg4 at 10 fps. ``faststart`` puts the index
    first, so a truncated copy still opens and runs out of frames part-way."""
    import av
    from skimage import data

    cat = data.chelsea()[::4, ::4]
    options = {"movflags": "faststart"} if faststart else {}
    with av.open(str(path), "w", options=options) as container:
        stream = container.add_stream("mpeg4", rate=CLIP_FPS)
        stream.width, stream.height, stream.pix_fmt = CLIP_WIDTH, CLIP_HEIGHT, "yuv420p"
        for i in range(CLIP_FRAMES):
            rgb = np.ascontiguousarray(cat[:CLIP_HEIGHT, 6 * i : 6 * i + CLIP_WIDTH])
            container.mux(stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")))
        container.mux(stream.encode(None))


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("video") / "clip.mp4"
    _write_clip(path)
    return path


def _predict(checkpoint: Path, *overrides: str) -> dict:
    """In-process ``superdepth-predict`` with the shipped configuration (a subprocess costs seconds of imports)."""
    from hydra import compose, initialize_config_dir

    from superdepth.config import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("predict", overrides=[f"checkpoint={checkpoint}", "progress_bar=false", *overrides])
    return predict(cfg)


def _frame_files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def test_video_frames_are_predicted_into_a_subfolder_and_a_disparity_video(checkpoint, clip, tmp_path):
    result = _predict(checkpoint, f"input={clip}", f"output_dir={tmp_path}", "batch_size=2", "video_out=true")
    assert result["failed"] == {}
    expected = {f"clip_{i:06d}{suffix}" for i in range(CLIP_FRAMES) for suffix in ("_disp.png", "_depth.npy")}
    assert _frame_files(tmp_path / "clip") == expected  # batches of 2 over 5 frames: none lost, none doubled
    for i in range(CLIP_FRAMES):
        with Image.open(tmp_path / "clip" / f"clip_{i:06d}_disp.png") as png:
            assert png.size == (CLIP_WIDTH, CLIP_HEIGHT) and png.mode == "RGB"
        depth = np.load(tmp_path / "clip" / f"clip_{i:06d}_depth.npy")
        assert depth.shape == (CLIP_HEIGHT, CLIP_WIDTH) and np.isfinite(depth).all() and (depth > 0).all()
    with VideoReader(tmp_path / "clip_disp.mp4") as video:
        assert video.frame_rate == CLIP_FPS and video.header_frames == CLIP_FRAMES
        frames = [rgb for _, rgb in video]
    assert len(frames) == CLIP_FRAMES and frames[0].shape == (CLIP_HEIGHT, CLIP_WIDTH, 3)
    first_png = np.asarray(Image.open(tmp_path / "clip" / "clip_000000_disp.png"), dtype=np.float32)
    assert np.abs(frames[0] - first_png).mean() < 12  # the video holds the colour-mapped disparity (lossy)


def test_every_n_frames_labels_frames_by_their_index_in_the_video(checkpoint, clip, tmp_path):
    # Frame 2, decoded here and saved losslessly, sits in the same folder as the clip: a mixed input.
    with VideoReader(clip) as video:
        decoded = dict(video)
    assert sorted(decoded) == list(range(CLIP_FRAMES))
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    (mixed / "clip.mp4").write_bytes(clip.read_bytes())
    Image.fromarray(decoded[2]).save(mixed / "frame2.png")
    out = tmp_path / "out"
    result = _predict(checkpoint, f"input={mixed}", f"output_dir={out}", "every_n_frames=2")
    assert result["failed"] == {}
    assert _frame_files(out / "clip") == {f"clip_{i:06d}{s}" for i in (0, 2, 4) for s in ("_disp.png", "_depth.npy")}
    # The file named 000002 is the prediction for the video's third frame, not for the second one kept.
    np.testing.assert_allclose(
        np.load(out / "clip" / "clip_000002_depth.npy"), np.load(out / "frame2_depth.npy"), rtol=1e-4
    )
    capped = _predict(
        checkpoint, f"input={clip}", f"output_dir={tmp_path / 'capped'}", "every_n_frames=2", "max_frames=2"
    )
    assert capped["failed"] == {}
    assert sorted(p.name for p in (tmp_path / "capped" / "clip").glob("*_disp.png")) == [
        "clip_000000_disp.png",
        "clip_000002_disp.png",
    ]


def test_truncated_video_keeps_the_frames_before_it_stopped(checkpoint, tmp_path):
    whole = tmp_path / "whole.mp4"
    _write_clip(whole, faststart=True)
    truncated = tmp_path / "cut.mp4"
    truncated.write_bytes(whole.read_bytes()[: whole.stat().st_size * 2 // 3])
    result = _predict(checkpoint, f"input={truncated}", f"output_dir={tmp_path / 'out'}")
    reason = result["failed"][str(truncated)]
    stopped_at = int(reason.split("stopped at frame ")[1].split(",")[0])
    assert 0 < stopped_at < CLIP_FRAMES and "truncated" in reason
    kept = {f"cut_{i:06d}{s}" for i in range(stopped_at) for s in ("_disp.png", "_depth.npy")}
    assert _frame_files(tmp_path / "out" / "cut") == kept


def test_video_reader_refuses_bad_files_and_arguments(clip, tmp_path):
    noise = tmp_path / "noise.mp4"
    noise.write_bytes(np.random.default_rng(1).bytes(2048))
    with pytest.raises(VideoDecodeError, match="noise.mp4"):
        VideoReader(noise)
    with pytest.raises(ValueError, match="every_n_frames"):
        VideoReader(clip, every_n_frames=0)
    with VideoReader(clip, every_n_frames=3, max_frames=1) as video:
        assert video.frame_count == 1 and [i for i, _ in video] == [0]


def test_a_focal_length_for_several_image_widths_and_a_baseline_in_millimetres_are_warned_about(
    checkpoint, tmp_path, caplog
):
    import logging

    # focal_px is one focal length in pixels at the input width: right for one width of a mixed folder at most.
    folder = tmp_path / "mixed"
    folder.mkdir()
    for name, width in (("narrow.png", 64), ("wide.png", 128)):  # the network's aspect ratio: nothing else to warn
        Image.fromarray(np.full((width // 2, width, 3), 100, np.uint8)).save(folder / name)
    with caplog.at_level(logging.WARNING, logger="superdepth.predict"):
        result = _predict(
            checkpoint, f"input={folder}", f"output_dir={tmp_path / 'out'}", "focal_px=500", "baseline_m=120"
        )
    assert result["failed"] == {}
    assert "focal_px=500 is a focal length at one image width, but the inputs are 64 and 128 px wide" in caplog.text
    assert "baseline_m=120: metres" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="superdepth.predict"):
        _predict(checkpoint, f"input={folder / 'wide.png'}", f"output_dir={tmp_path / 'one'}", "focal_px=500")
    assert "focal_px" not in caplog.text and "baseline_m" not in caplog.text
