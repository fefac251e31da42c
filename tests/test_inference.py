"""The Python inference API (superdepth.load), weights files and SuperDepthModule.load_from_checkpoint."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from PIL import Image

import superdepth
from superdepth.checkpoint import CheckpointError, CorruptCheckpointError, load_module
from superdepth.config import CONF_DIR
from superdepth.errors import ConfigError
from superdepth.export import export
from superdepth.io.ply import write_ply
from superdepth.system import SuperDepthModule
from superdepth.weights import is_weights_file, read_weights, write_weights

ODD_SIZE = (477, 720)  # height, width: neither a multiple of 32 nor the network's aspect ratio


@pytest.fixture(scope="module")
def checkpoint(one_step_checkpoint) -> Path:
    return one_step_checkpoint


@pytest.fixture(scope="module")
def photo(tmp_path_factory) -> tuple[Path, np.ndarray]:
    rng = np.random.default_rng(0)
    # Smooth structure plus noise: a disparity that varies over the image.
    v, u = np.mgrid[0 : ODD_SIZE[0], 0 : ODD_SIZE[1]]
    base = np.stack([u / ODD_SIZE[1], v / ODD_SIZE[0], 0.5 + 0.5 * np.sin(u / 37.0)], axis=-1) * 200
    rgb = np.clip(base + rng.normal(0, 20, base.shape), 0, 255).astype(np.uint8)
    path = tmp_path_factory.mktemp("photo") / "photo.png"
    Image.fromarray(rgb).save(path)  # lossless: the file holds exactly rgb
    return path, rgb


@pytest.fixture(scope="module")
def model(checkpoint):
    return superdepth.load(checkpoint, device="cpu")


def test_every_input_form_gives_the_same_map_at_the_input_size(model, photo):
    path, rgb = photo
    from_path = model.depth(path)
    assert from_path.shape == ODD_SIZE and from_path.dtype == np.float32
    assert np.isfinite(from_path).all() and (from_path > 0).all()
    np.testing.assert_allclose(model.depth(str(path)), from_path, rtol=1e-6)
    np.testing.assert_allclose(model.depth(Image.open(path)), from_path, rtol=1e-6)
    np.testing.assert_allclose(model.depth(rgb), from_path, rtol=1e-6)
    tensor = torch.from_numpy(rgb).permute(2, 0, 1).float().div(255)
    batch = model.depth(torch.stack([tensor, tensor]))
    assert batch.shape == (2, 1, *ODD_SIZE) and torch.is_tensor(batch)
    np.testing.assert_allclose(batch[1, 0].numpy(), from_path, rtol=1e-5)
    np.testing.assert_allclose(model.depth(tensor)[0, 0].numpy(), from_path, rtol=1e-5)


def test_bf16_inference_is_within_one_percent_of_float32(checkpoint, photo):
    _, rgb = photo
    full = superdepth.load(checkpoint, device="cpu").disparity(rgb)
    fast = superdepth.load(checkpoint, device="cpu", precision="bf16").disparity(rgb)
    assert fast.dtype == np.float32 and fast.shape == full.shape
    relative = np.abs(fast - full) / full
    assert float(np.median(relative)) < 0.01 and not np.array_equal(fast, full)  # bf16 did run


def test_compiled_inference_predicts_what_eager_inference_predicts(checkpoint, photo, monkeypatch):
    from superdepth import compilation, inference

    _, rgb = photo
    eager = superdepth.load(checkpoint, device="cpu").disparity(rgb)
    # aot_eager: the captured graph on the eager kernels (seconds, not inductor's minutes of code generation).
    monkeypatch.setattr(
        inference, "compile_modules", lambda m, d, key: compilation.compile_modules(m, d, key, backend="aot_eager")
    )
    compiled = superdepth.load(checkpoint, device="cpu", compile=True)
    assert compiled.compiled and compiled.module.depth_net._compiled_call_impl is not None
    np.testing.assert_array_equal(compiled.disparity(rgb), eager)


@pytest.mark.parametrize("bad", [{"precision": "16"}, {"compile": "yes"}])
def test_bad_speed_options_are_refused_by_name(checkpoint, bad):
    with pytest.raises(ConfigError, match=next(iter(bad))):
        superdepth.load(checkpoint, device="cpu", **bad)


def test_the_network_sees_an_image_resized_as_in_training(model, photo, monkeypatch):
    # Training decodes with PIL and shrinks with its antialiased bilinear filter; a plain bilinear interpolation
    # of a 720 px image to the network's width samples 2 of every 5-6 pixels and keeps their noise (aliasing).
    from superdepth.data.transforms import RESIZE_FILTER

    _, rgb = photo
    seen = []
    predict = model.module.predict_disparity
    monkeypatch.setattr(model.module, "predict_disparity", lambda images: seen.append(images) or predict(images))
    model.disparity(rgb)
    network_input = seen[0][0]
    height, width = network_input.shape[-2:]
    assert (height, width) != rgb.shape[:2]
    trained = Image.fromarray(rgb).resize((width, height), resample=RESIZE_FILTER)
    expected = torch.from_numpy(np.asarray(trained)).permute(2, 0, 1).float() / 255
    difference = (network_input - expected).abs()
    # PIL rounds to uint8 (at most 0.5 / 255) and computes its weights in fixed point.
    assert float(difference.mean()) < 0.5 / 255 and float(difference.max()) < 3 / 255


def test_depth_is_focal_times_baseline_over_disparity(model, photo):
    _, rgb = photo
    disparity = model.disparity(rgb)
    width = rgb.shape[1]
    # The training calibration: fx / W and the baseline recorded from the first batch.
    assert model.focal_over_width > 0 and model.baseline > 0
    expected = model.focal_over_width * model.baseline / disparity
    np.testing.assert_allclose(model.depth(rgb), expected, rtol=1e-5)
    K = np.array([[500.0, 0, 300], [0, 500, 200], [0, 0, 1]])
    np.testing.assert_allclose(model.depth(rgb, K=K, baseline=0.3), 500.0 * 0.3 / (disparity * width), rtol=1e-5)
    with pytest.raises(ConfigError, match="baseline"):
        model.depth(rgb, baseline=-1.0)
    with pytest.raises(ConfigError, match="K must be"):
        model.depth(rgb, K=np.eye(2))


def test_the_api_writes_what_superdepth_predict_writes(model, photo, checkpoint, tmp_path):
    path, _ = photo
    result = subprocess.run(
        [sys.executable, "-m", "superdepth.predict", f"checkpoint={checkpoint}", f"input={path}",
         f"output_dir={tmp_path}", "progress_bar=false", "device=cpu"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    written = np.load(tmp_path / "photo_depth.npy")
    np.testing.assert_allclose(model.depth(path), written, rtol=1e-5)
    # The aspect ratio change is said, not silent.
    assert "stretched to the network's 128x64" in result.stdout + result.stderr


def test_native_resize_runs_at_the_image_size(checkpoint, photo):
    _, rgb = photo
    native = superdepth.load(checkpoint, device="cpu", resize="native")
    disparity = native.disparity(rgb)
    assert disparity.shape == ODD_SIZE and np.isfinite(disparity).all()
    # At a size that needs no padding, native is the network itself on the untouched image.
    crop = rgb[:64, :128]
    direct = native.module.predict_disparity(torch.from_numpy(crop).permute(2, 0, 1)[None].float() / 255)
    np.testing.assert_allclose(native.disparity(crop), direct[0, 0].detach().numpy(), rtol=1e-5, atol=1e-7)
    with pytest.raises(ConfigError, match="resize"):
        superdepth.load(checkpoint, resize="crop")


@pytest.mark.parametrize("scale", [0.5, 2.0, 4.0])
def test_the_training_intrinsics_scale_as_the_loaders_scale_them(model, scale):
    # Pixel centres (align_corners=False): cx' = (cx + 0.5) s - 0.5, as every loader and the warps take K.
    from superdepth.geometry.camera import scale_intrinsics

    trained = torch.from_numpy(model.intrinsics(model.width, model.height))
    expected = scale_intrinsics(trained[None], scale, scale)[0].numpy()
    got = model.intrinsics(int(model.width * scale), int(model.height * scale))
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)


def test_bad_images_are_refused_with_what_was_expected(model):
    with pytest.raises(ConfigError, match=r"\(H, W, 3\) uint8"):
        model.depth(np.zeros((10, 10), dtype=np.uint8))
    with pytest.raises(ConfigError, match=r"in \[0, 1\]"):
        model.depth(torch.full((1, 3, 8, 8), 255.0))
    with pytest.raises(ConfigError, match="got int"):
        model.depth(3)


def test_load_from_checkpoint_is_the_checked_loader(checkpoint):
    module = SuperDepthModule.load_from_checkpoint(checkpoint)
    reference, _ = load_module(checkpoint)
    assert not module.training
    for (name, a), (_, b) in zip(module.state_dict().items(), reference.state_dict().items()):
        assert torch.equal(a, b), name
    with pytest.raises(TypeError, match="stored in the file"):
        SuperDepthModule.load_from_checkpoint(checkpoint, lr=1.0)


def test_training_records_the_principal_point(model, checkpoint):
    K = model.intrinsics(160, 48)
    assert K is not None and K[0, 0] > 0 and K[1, 1] > 0
    # The synthetic world's camera has its principal point near the centre, not exactly on it.
    assert 0.3 * 160 < K[0, 2] < 0.7 * 160 and 0.3 * 48 < K[1, 2] < 0.7 * 48
    assert model.focal_px(160) == pytest.approx(K[0, 0], rel=1e-5)


# ---------------------------------------------------------------------------------------------- weights files
@pytest.fixture(scope="module")
def weights(checkpoint, tmp_path_factory) -> Path:
    module, cfg = load_module(checkpoint)
    return write_weights(module, cfg, tmp_path_factory.mktemp("weights") / "model.safetensors")


def test_a_weights_file_predicts_what_its_checkpoint_predicts(weights, checkpoint, photo):
    _, rgb = photo
    from_checkpoint = superdepth.load(checkpoint, device="cpu").depth(rgb)
    from_weights = superdepth.load(weights, device="cpu").depth(rgb)
    np.testing.assert_array_equal(from_weights, from_checkpoint)
    assert is_weights_file(weights) and not is_weights_file(checkpoint)
    assert weights.stat().st_size < checkpoint.stat().st_size / 2  # no optimiser state
    # Pickle-free: an 8-byte length, a JSON header and raw tensors (safetensors); no data paths in the header.
    (length,) = struct.unpack("<Q", weights.read_bytes()[:8])
    header = json.loads(weights.read_bytes()[8 : 8 + length])
    assert "/tmp" not in header["__metadata__"]["config"]  # no machine's data paths in a shared file


def test_a_half_precision_weights_file_is_smaller_and_close(checkpoint, photo, tmp_path):
    module, cfg = load_module(checkpoint)
    full = write_weights(module, cfg, tmp_path / "full.safetensors")
    half = write_weights(module, cfg, tmp_path / "half.safetensors", half=True)
    assert half.stat().st_size < 0.6 * full.stat().st_size
    _, rgb = photo
    reference = superdepth.load(full, device="cpu").disparity(rgb)
    np.testing.assert_allclose(superdepth.load(half, device="cpu").disparity(rgb), reference, rtol=2e-2)


def _rewrite_metadata(source: Path, target: Path, change) -> Path:
    import safetensors.torch

    with safetensors.safe_open(str(source), framework="pt") as file:
        metadata = dict(file.metadata())
    tensors = safetensors.torch.load_file(str(source))
    metadata, tensors = change(metadata, tensors)
    safetensors.torch.save_file(tensors, str(target), metadata=metadata)
    return target


def test_tampered_weights_files_are_refused(weights, tmp_path):
    marker = tmp_path / "ran"

    def untrusted_target(metadata, tensors):
        config = json.loads(metadata["config"])
        config["model"]["stereo_loss"] = {"_target_": "pathlib.Path.touch", "self": str(marker)}
        return {**metadata, "config": json.dumps(config)}, tensors

    evil = _rewrite_metadata(weights, tmp_path / "evil.safetensors", untrusted_target)
    with pytest.raises(CheckpointError, match="pathlib.Path.touch"):
        read_weights(evil)
    assert not marker.exists()

    def nan_weights(metadata, tensors):
        name = next(k for k, v in tensors.items() if v.is_floating_point() and v.numel() > 1)
        tensors[name] = tensors[name].clone().fill_(float("nan"))
        return metadata, tensors

    with pytest.raises(CheckpointError, match="non-finite"):
        read_weights(_rewrite_metadata(weights, tmp_path / "nan.safetensors", nan_weights))

    def wrong_shape(metadata, tensors):
        name = next(k for k, v in tensors.items() if v.ndim == 4)
        tensors[name] = tensors[name][:, :1].clone()
        return metadata, tensors

    with pytest.raises(CheckpointError, match="other shapes"):
        read_weights(_rewrite_metadata(weights, tmp_path / "shape.safetensors", wrong_shape))

    with pytest.raises(CheckpointError, match="not a superdepth weights file"):
        read_weights(_rewrite_metadata(weights, tmp_path / "other.safetensors", lambda m, t: ({}, t)))

    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    with pytest.raises(CorruptCheckpointError, match="truncated"):
        read_weights(truncated)


def test_superdepth_export_writes_a_checked_weights_file(checkpoint, tmp_path):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(
            "export", overrides=[f"checkpoint={checkpoint}", f"output_dir={tmp_path}", "formats=[weights]", "half=true"]
        )
    report = export(cfg)
    path = tmp_path / "superdepth.safetensors"
    assert report["files"][str(path)]["max_abs"] < 2e-3 and is_weights_file(path)
    assert json.loads((tmp_path / "export.json").read_text())["files"][str(path)]["bytes"] == path.stat().st_size
    # A weights file is a model file like a checkpoint: it exports too.
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        again = compose(
            "export",
            overrides=[f"checkpoint={path}", f"output_dir={tmp_path}/ts", "formats=[torchscript]", "variants=[plain]"],
        )
    assert export(again)["files"][f"{tmp_path}/ts/superdepth_plain.pt"]["max_abs"] < 1e-4
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        bad = compose("export", overrides=[f"checkpoint={checkpoint}", f"output_dir={tmp_path}/x", "formats=[pkl]"])
    with pytest.raises(ConfigError, match=r"formats=\['pkl'\]"):
        export(bad)
    assert not (tmp_path / "x").exists()


def test_a_point_cloud_uses_the_principal_point(tmp_path):
    depth = np.full((4, 6), 2.0, dtype=np.float32)
    colours = np.zeros((4, 6, 3), dtype=np.uint8)
    K = np.array([[10.0, 0, 1.0], [0, 20.0, 3.0], [0, 0, 1]])
    path = tmp_path / "cloud.ply"
    write_ply(path, depth, colours, K)
    data = path.read_bytes()
    body = data[data.index(b"end_header\n") + len(b"end_header\n") :]
    vertices = np.frombuffer(body, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "u1", 3)])
    # Pixel (u=1, v=3) is the principal point: it lies on the optical axis.
    on_axis = vertices[3 * 6 + 1]
    assert on_axis["x"] == 0 and on_axis["y"] == 0 and on_axis["z"] == 2.0
    assert vertices[0]["x"] == pytest.approx((0 - 1.0) * 2.0 / 10.0)
    assert vertices[0]["y"] == pytest.approx((0 - 3.0) * 2.0 / 20.0)


def test_torch_hub_loads_a_weights_file_from_the_repository(weights, photo):
    from helpers import REPO_ROOT

    model = torch.hub.load(str(REPO_ROOT), "superdepth", weights=str(weights), source="local", device="cpu")
    _, rgb = photo
    np.testing.assert_array_equal(model.depth(rgb), superdepth.load(weights, device="cpu").depth(rgb))


def test_evaluating_a_weights_file_needs_a_data_choice_and_then_scores_it(weights, checkpoint, tiny_world, tmp_path):
    from superdepth.evaluation.depth import evaluate_depth

    from helpers.runs import tiny_world_overrides

    def evaluate(model: Path, *extra: str) -> dict:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose("eval", overrides=[f"checkpoint={model}", f"output_dir={tmp_path / model.stem}", *extra])
        return evaluate_depth(cfg)

    with pytest.raises(ConfigError, match="data=<group>"):
        evaluate(weights)
    data = ["data=synthetic", *tiny_world_overrides(tiny_world), "progress_bar=false", "device=cpu"]
    assert evaluate(weights, *data)["metrics"] == evaluate(checkpoint, *data)["metrics"]
