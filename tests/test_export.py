"""Export: ONNX (checked under onnxruntime) and TorchScript, plain and flip-augmented, from a real checkpoint."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from superdepth.checkpoint import CheckpointError, load_module
from superdepth.config import CONF_DIR
from superdepth.networks.flip import blend_flipped

from helpers.runs import write_tampered_checkpoint


@pytest.fixture(scope="module")
def checkpoint(one_step_checkpoint) -> Path:
    return one_step_checkpoint


def export_cfg(checkpoint: Path, output_dir: Path, *extra: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("export", overrides=[f"checkpoint={checkpoint}", f"output_dir={output_dir}", *extra])


def test_exports_match_pytorch_for_both_variants_and_formats(checkpoint, tmp_path):
    import onnxruntime

    from superdepth.export import export

    report = export(export_cfg(checkpoint, tmp_path))
    names = {Path(p).name for p in report["files"]}
    assert names == {"superdepth_plain.onnx", "superdepth_plain.pt", "superdepth_flip.onnx", "superdepth_flip.pt"}
    assert json.loads((tmp_path / "export.json").read_text()) == report
    assert all(e["max_abs"] <= 1e-4 for e in report["files"].values())

    # Independently of export(): a new batch size through the ONNX file, against the checkpoint's model.
    module, _ = load_module(checkpoint)
    dispnet = module.depth_net.depth_net
    images = torch.rand(3, 3, 64, 128)
    with torch.no_grad():
        plain = dispnet(images)[0]
        mirrored_back = torch.flip(dispnet(torch.flip(images, dims=[-1]))[0], dims=[-1])
        fused = blend_flipped(plain, mirrored_back)
    for variant, want in (("plain", plain), ("flip", fused)):
        session = onnxruntime.InferenceSession(str(tmp_path / f"superdepth_{variant}.onnx"))
        got = session.run(None, {"image": images.numpy()})[0]
        assert got.shape == (3, 1, 64, 128)
        np.testing.assert_allclose(got, want.numpy(), atol=1e-4, rtol=1e-3)
        scripted = torch.jit.load(str(tmp_path / f"superdepth_{variant}.pt"))
        torch.testing.assert_close(scripted(images), want, atol=1e-5, rtol=1e-4)
    # The two variants really differ (the flip variant fuses a second pass).
    assert not torch.allclose(plain, fused)


@pytest.mark.parametrize("flip_augmentation", [False, True])
def test_export_names_the_variant_that_predicts_what_superdepth_predict_does(checkpoint, tmp_path, flip_augmentation):
    # A model trained with the flip-augmentation layer blends in every forward pass: its plain graph is not what
    # predict / eval / superdepth.load compute. The layer holds no weights, so one checkpoint serves both models.
    from superdepth.export import export

    stored = torch.load(checkpoint, map_location="cpu", weights_only=True)
    stored["superdepth"]["config"]["model"]["flip_augmentation"] = flip_augmentation
    path = tmp_path / "model.ckpt"
    torch.save(stored, path)
    report = export(export_cfg(path, tmp_path / "out", "formats=[torchscript]"))
    assert report["matches_prediction"] == ("flip" if flip_augmentation else "plain")
    module, _ = load_module(path)
    images = torch.rand(2, 3, 64, 128)
    with torch.no_grad():
        predicted = module.predict_disparity(images)
    graphs = {v: torch.jit.load(str(tmp_path / "out" / f"superdepth_{v}.pt"))(images) for v in ("plain", "flip")}
    torch.testing.assert_close(graphs[report["matches_prediction"]], predicted, atol=1e-5, rtol=1e-4)
    other = "plain" if report["matches_prediction"] == "flip" else "flip"
    assert not torch.allclose(graphs[other], predicted, atol=1e-5, rtol=1e-4)


def test_export_refuses_a_tampered_checkpoint_without_running_it(tmp_path):
    from superdepth.export import export

    evil = tmp_path / "evil.ckpt"
    marker = write_tampered_checkpoint(evil)
    with pytest.raises(CheckpointError, match="refused"):
        export(export_cfg(evil, tmp_path / "out"))
    assert not marker.exists() and not (tmp_path / "out").exists()


def test_export_refuses_a_size_that_is_not_a_multiple_of_32(checkpoint, tmp_path):
    from superdepth.export import export

    with pytest.raises(ValueError, match=r"100x64 is not a multiple of 32 in width.*96x64"):
        export(export_cfg(checkpoint, tmp_path, "width=100", "height=64"))


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("check_batches=0", r"check_batches=0: an integer >= 1"),
        ("opset=5", r"opset=5: an integer from 7 to 20"),
        ("atol=-1", r"atol=-1: a finite number >= 0"),
        ("half_rtol=nan", r"half_rtol=nan: a finite number >= 0"),
        ("variants=[]", r"variants=\[\]: at least one of \['plain', 'flip'\]"),
    ],
)
def test_bad_settings_are_refused_by_key_before_anything_is_written(checkpoint, tmp_path, override, message):
    from superdepth.errors import ConfigError
    from superdepth.export import export

    with pytest.raises(ConfigError, match=message):
        export(export_cfg(checkpoint, tmp_path / "out", override))
    assert not (tmp_path / "out").exists()


def test_a_single_variant_or_format_may_be_given_without_brackets(checkpoint, tmp_path):
    from superdepth.export import export

    report = export(export_cfg(checkpoint, tmp_path, "variants=plain", "formats=torchscript"))
    assert [Path(p).name for p in report["files"]] == ["superdepth_plain.pt"]


def test_a_file_that_fails_its_check_is_removed(checkpoint, tmp_path, monkeypatch):
    import superdepth.export
    from superdepth.export import export

    def differs(name, got, want, atol, rtol):
        raise RuntimeError(f"{name}: exported output differs from PyTorch (stand-in)")

    monkeypatch.setattr(superdepth.export, "check_exported_output", differs)
    with pytest.raises(RuntimeError, match=r"superdepth_flip\.pt: exported output differs"):
        export(export_cfg(checkpoint, tmp_path, "variants=[flip]", "formats=[torchscript]"))
    assert not (tmp_path / "superdepth_flip.pt").exists() and not (tmp_path / "export.json").exists()


def test_unknown_variant_is_named(checkpoint, tmp_path):
    from superdepth.export import export

    with pytest.raises(ValueError, match=r"formats=\['onnx', 'tflite'\]: unknown \['tflite'\]"):
        export(export_cfg(checkpoint, tmp_path, "formats=[onnx,tflite]"))
