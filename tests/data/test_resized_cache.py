"""The on-disk cache of pre-resized training images (data.resized_cache): identical samples, built once with
progress, invalidated by each source's size and mtime, broken entries re-made, paths kept inside the cache."""

from __future__ import annotations

import logging
import os
import pickle
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from PIL import Image

import superdepth.data.kitti.frames as frames_module
import superdepth.data.resized_cache as resized_cache_module
from superdepth.config import CONF_DIR
from superdepth.data.datamodule import KittiDataModule
from superdepth.data.kitti.frames import read_rgb_image
from superdepth.data.resized_cache import ResizedImageCache, read_entry_header
from superdepth.data.transforms import image_to_uint8, resize_to_uint8
from superdepth.errors import ConfigError, DataError

W, H = 96, 32  # from the tiny world's 160x48: x and y shrink by different, non-integer factors
DRIVE = "2030_01_01/2030_01_01_drive_0001_sync"


def _module(world: Path, cache_dir: Path | None, **options) -> KittiDataModule:
    return KittiDataModule(
        layout="raw",
        root=world / "raw",
        split_dir=world / "splits" / "synthetic",
        height=H,
        width=W,
        num_workers=0,
        gt=None,
        context_offsets=[-1, 1],
        augment={"flip_probability": 0.5, "flip_mode": "swap", "colour": None},
        resized_cache=cache_dir is not None,
        resized_cache_dir=cache_dir,
        **options,
    )


def _samples(dataset) -> list[dict]:
    out = []
    for index in range(len(dataset)):
        torch.manual_seed(index)  # the same flips in both datasets
        out.append(dataset[index])
    return out


def _assert_close_samples(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert set(x) == set(y)
        for key, value in x.items():
            if isinstance(value, torch.Tensor):
                assert value.dtype == y[key].dtype and value.shape == y[key].shape, key
                assert torch.allclose(value.double(), y[key].double(), rtol=0, atol=1e-6), key
            else:
                assert value == y[key], key


@pytest.fixture()
def own_world(tiny_world, tmp_path) -> Path:
    """A copy of the tiny world's raw tree that a test may alter (the session's world is read-only)."""
    shutil.copytree(tiny_world / "raw", tmp_path / "world" / "raw")
    return tmp_path / "world" / "raw"


def _source(root: Path, camera: int = 2, frame: int = 1) -> Path:
    return root / DRIVE / f"image_0{camera}" / "data" / f"{frame:010d}.png"


def test_samples_from_the_cache_equal_decoded_ones_without_decoding(tiny_world, tmp_path, monkeypatch, caplog):
    cached = _module(tiny_world, tmp_path / "cache")
    with caplog.at_level(logging.INFO, logger="superdepth.data.resized_cache"):
        cached.prepare_data()
    assert "14 images, 14 made" in caplog.text and "images/s" in caplog.text
    plain = _module(tiny_world, None)
    plain.setup("fit")
    cached.setup("fit")
    folder = cached.datasets["train"]._resized.folder
    entries = sorted(folder.rglob("*.u8"))
    assert len(entries) == 14 and folder.name == f"{W}x{H}" and folder.is_relative_to(tmp_path / "cache")
    expected = {stage: _samples(plain.datasets[stage]) for stage in ("train", "val")}

    # Training: 2 cameras x frames 0-3 (flips swap, so context partners too); validation: no partners of context.
    # From here on no image may be decoded: the cached samples come from the entries alone.
    def no_decoding(path):
        raise AssertionError(f"decoded {path}")

    monkeypatch.setattr(frames_module, "read_rgb_image", no_decoding)
    monkeypatch.setattr(resized_cache_module, "read_rgb_image", no_decoding)
    for stage in ("train", "val"):
        _assert_close_samples(expected[stage], _samples(cached.datasets[stage]))
    # Evaluation splits are read once per run: they decode (and would fail here).
    cached.setup("test")
    assert cached.datasets["test"]._resized is None


def test_a_cache_that_resized_another_way_gives_other_samples(tiny_world, tmp_path, monkeypatch):
    # The comparison above must be able to fail: entries made with another filter differ from decoded samples.
    def nearest(image, width, height):
        return image_to_uint8(image.resize((width, height), resample=Image.Resampling.NEAREST))

    monkeypatch.setattr(resized_cache_module, "resize_to_uint8", nearest)
    cached, plain = _module(tiny_world, tmp_path / "cache"), _module(tiny_world, None)
    cached.prepare_data()
    cached.setup("fit")
    plain.setup("fit")
    with pytest.raises(AssertionError):
        _assert_close_samples(_samples(plain.datasets["train"]), _samples(cached.datasets["train"]))


def test_prepare_data_builds_once_and_the_config_keys(tiny_world, tmp_path, caplog):
    module = _module(tiny_world, tmp_path / "cache")
    module.prepare_data()
    with caplog.at_level(logging.INFO, logger="superdepth.data.resized_cache"):
        module.prepare_data()
    assert "14 images, 0 made" in caplog.text
    with pytest.raises(ConfigError, match="data.resized_cache must be true or false"):
        KittiDataModule(root=tiny_world / "raw", resized_cache="false", resized_cache_dir=tmp_path)
    with pytest.raises(ConfigError, match="data.resized_cache_dir"):
        KittiDataModule(root=tiny_world / "raw", resized_cache=True)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"paths.cache_dir={tmp_path}"])
    assert cfg.data.resized_cache is False and Path(cfg.data.resized_cache_dir).parent == tmp_path


def test_a_changed_source_is_remade_and_each_resolution_has_its_own_folder(own_world, tmp_path):
    cache = ResizedImageCache(tmp_path / "cache", own_world, W, H)
    sources = [_source(own_world, camera, frame) for camera in (2, 3) for frame in range(4)]
    assert cache.build(sources, progress=False).made == 8
    assert cache.build(sources, progress=False).made == 0
    touched = _source(own_world)
    header = read_entry_header(cache.entry_path(touched))
    assert header["source"] == f"{DRIVE}/image_02/data/0000000001.png"
    assert (header["bytes"], header["width"], header["height"]) == (touched.stat().st_size, 160, 48)

    stat = touched.stat()
    os.utime(touched, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))  # touch: same bytes, a new mtime
    assert [cache.is_current(s) for s in sources].count(False) == 1 and not cache.is_current(touched)
    assert cache.build(sources, progress=False).made == 1
    assert read_entry_header(cache.entry_path(touched))["mtime_ns"] == stat.st_mtime_ns + 10**9

    # Rewritten with other pixels (and a new mtime): the loader serves the new image, not the cached one.
    Image.fromarray(np.full((48, 160, 3), 7, dtype=np.uint8)).save(touched)
    os.utime(touched, ns=(stat.st_atime_ns, stat.st_mtime_ns + 2 * 10**9))
    view, size = cache.load(touched)
    assert size == (160, 48) and view.shape == (3, H, W) and bool((view == 7).all())
    assert cache.is_current(touched)

    other = ResizedImageCache(tmp_path / "cache", own_world, 64, 32)
    assert other.folder.parent == cache.folder.parent and other.folder.name == "64x32" != cache.folder.name
    assert other.build(sources[:2], progress=False).made == 2 and other.load(sources[1])[0].shape == (3, 32, 64)
    # Another data root with the same relative paths gets its own folder.
    assert ResizedImageCache(tmp_path / "cache", tmp_path / "elsewhere" / "raw", W, H).folder != cache.folder


def test_another_filter_or_pillow_version_remakes_the_entries(own_world, tmp_path, monkeypatch):
    source = _source(own_world)
    ResizedImageCache(tmp_path / "cache", own_world, W, H).build([source], progress=False)
    monkeypatch.setattr(resized_cache_module, "pipeline_tag", lambda: "Pillow 0.0 NEAREST")
    changed = ResizedImageCache(tmp_path / "cache", own_world, W, H)
    assert not changed.is_current(source)
    assert changed.build([source], progress=False).made == 1
    assert read_entry_header(changed.entry_path(source))["resize"] == "Pillow 0.0 NEAREST"


@pytest.mark.parametrize("damage", ["truncate", "empty", "flip_pixel", "garbage_header", "too_long"])
def test_a_broken_entry_is_remade_with_a_warning(damage, own_world, tmp_path, caplog):
    cache = ResizedImageCache(tmp_path / "cache", own_world, W, H)
    source = _source(own_world)
    cache.build([source], progress=False)
    entry = cache.entry_path(source)
    data = bytearray(entry.read_bytes())
    if damage == "truncate":
        data = data[: len(data) - 100]
    elif damage == "empty":
        data = bytearray()
    elif damage == "flip_pixel":
        data[-1] ^= 0xFF
    elif damage == "garbage_header":
        data[12:20] = b"\xff" * 8
    else:
        data += b"\0" * 3
    entry.write_bytes(bytes(data))
    expected = resize_to_uint8(read_rgb_image(source), W, H)
    with caplog.at_level(logging.WARNING, logger="superdepth.data.resized_cache"):
        view, _ = cache.load(source)
    assert torch.equal(view, expected)
    assert str(entry) in caplog.text and "re-making" in caplog.text
    assert cache.is_current(source) and torch.equal(cache.load(source)[0], expected)
    if damage in ("truncate", "empty", "too_long"):  # a build sees these from the header and the file length
        entry.write_bytes(bytes(data))
        assert cache.build([source], progress=False).made == 1


def test_entries_stay_inside_the_cache_folder(own_world, tmp_path):
    cache = ResizedImageCache(tmp_path / "cache", own_world, W, H)
    assert cache.entry_path(_source(own_world)).is_relative_to(cache.folder)
    for outside in (own_world / DRIVE / ".." / ".." / ".." / "x.png", tmp_path / "x.png", own_world):
        with pytest.raises(DataError, match="under the data root"):
            cache.entry_path(outside)
    # A `..` that stays below the root is collapsed, not copied into the cache's path.
    entry = cache.entry_path(own_world / DRIVE / ".." / DRIVE.split("/")[1] / "image_02" / "data" / "0.png")
    assert ".." not in entry.parts and entry.is_relative_to(cache.folder)


def test_an_undecodable_source_is_named(own_world, tmp_path):
    cache = ResizedImageCache(tmp_path / "cache", own_world, W, H)
    broken = _source(own_world)
    broken.write_bytes(b"not a png")
    with pytest.raises(DataError, match=str(broken)):
        cache.build([broken], progress=False)
    with pytest.raises(OSError, match=str(broken)):
        cache.load(broken)
    assert not cache.entry_path(broken).exists()


def test_an_unwritable_cache_warns_once_and_keeps_loading(own_world, tmp_path, monkeypatch, caplog):
    cache = pickle.loads(pickle.dumps(ResizedImageCache(tmp_path / "cache", own_world, W, H)))  # as in a worker

    def refuse(source, destination):
        raise PermissionError(13, "read-only", str(destination))

    monkeypatch.setattr(resized_cache_module.os, "replace", refuse)
    sources = [_source(own_world, 2, frame) for frame in range(2)]
    with caplog.at_level(logging.WARNING, logger="superdepth.data.resized_cache"):
        views = [cache.load(s)[0] for s in sources]
    assert all(torch.equal(v, resize_to_uint8(read_rgb_image(s), W, H)) for v, s in zip(views, sources))
    assert caplog.text.count("cannot write") == 1
    assert not [path for path in cache.folder.rglob("*") if path.is_file()]  # no temporary file left behind
    with pytest.raises(ConfigError, match="data.resized_cache_dir"):
        cache.build(sources, progress=False)


def test_building_in_processes_gives_the_same_files(own_world, tmp_path):
    sources = [_source(own_world, camera, frame) for camera in (2, 3) for frame in range(4)]
    parallel = ResizedImageCache(tmp_path / "parallel", own_world, W, H)
    assert parallel.build(sources, workers=2, progress=False).made == 8
    serial = ResizedImageCache(tmp_path / "serial", own_world, W, H)
    serial.build(sources, progress=False)
    for source in sources:
        assert parallel.entry_path(source).read_bytes() == serial.entry_path(source).read_bytes()


BUILD_AFTER_TORCH_RAN = """
import sys
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from superdepth.data.resized_cache import ResizedImageCache

root = Path(sys.argv[1]) / "images"
root.mkdir()
rng = np.random.default_rng(0)
for i in range(8):
    Image.fromarray(rng.integers(0, 256, (192, 256, 3), dtype=np.uint8)).save(root / f"{i}.png")
torch.rand(3, 1024, 1024).permute(1, 2, 0).contiguous()  # a parallel op: torch's thread pool has run
cache = ResizedImageCache(Path(sys.argv[1]) / "cache", root, 128, 96)  # 36,864 values a view: copied in parallel
assert cache.build(sorted(root.glob("*.png")), workers=2, progress=False).made == 8
"""


def test_build_processes_forked_after_torch_ran_do_not_hang(tmp_path):
    # In a training run torch's thread pool has run before prepare_data forks the build processes; a child's first
    # parallel op then waited forever for the parent's pool threads (seen in image_to_uint8's copy).
    process = subprocess.Popen([sys.executable, "-c", BUILD_AFTER_TORCH_RAN, str(tmp_path)], start_new_session=True)
    try:
        assert process.wait(timeout=120) == 0
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)  # the whole group: hung pool children too
        pytest.fail("building the cache in forked processes hung")
