"""Export a trained model: ONNX, TorchScript and weights files: ``python -m superdepth.export checkpoint=PATH``.

Console script ``superdepth-export``; configuration ``conf/export.yaml``. For each variant (``plain``: the
network alone; ``flip``: inside the flip-augmentation wrapper, which runs the image and its mirror and blends
them) and each format it writes ``<output_dir>/superdepth_<variant>.{onnx,pt}``. The exported graph maps an
image ``(B, 3, H, W)`` in [0, 1] to the finest disparity ``(B, 1, H, W)`` as a fraction of image width, at the
checkpoint's training resolution unless ``height`` / ``width`` are given (multiples of 32; the graph is traced
at that size).

Every file is checked before it is reported: the ONNX model under onnxruntime, the TorchScript module
reloaded from disk, each on random images against the PyTorch model, to ``atol`` + ``rtol`` (default 1e-4 and
1e-3). The measured errors go to ``<output_dir>/export.json``; a file outside tolerance is an error.
The checkpoint is loaded as data only (``weights_only=True``): a checkpoint that would run code is refused.
``export.json``'s ``matches_prediction`` names the variant that computes what ``superdepth-predict`` and
``superdepth-eval`` do: ``flip`` for a model trained with the flip-augmentation layer (it blends in every pass),
``plain`` otherwise (whose ``post_process=true`` is the ``flip`` graph).

``formats=[weights]`` writes ``<output_dir>/superdepth.safetensors``: the whole model's tensors (depth net, pose
net, training calibration) and the config that rebuilds it, pickle-free and without the optimiser state
(:mod:`superdepth.weights`); ``half=true`` stores them as float16. It is read back and checked like the others:
the same disparities as the checkpoint's, to the tolerance (float16: ``half_atol`` / ``half_rtol``). ONNX needs
the extra ``superdepth[export]``.
"""

from __future__ import annotations

import json
import logging
import math
import runpy
import warnings
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from torch import nn

from superdepth.config import check_resolution
from superdepth.errors import ConfigError
from superdepth.extras import require
from superdepth.model_files import load_model
from superdepth.output_folder import check_output_dir, create_output_dir
from superdepth.weights import read_weights, write_weights

__all__ = [
    "FinestDisparity",
    "check_exported_output",
    "export",
]

log = logging.getLogger(__name__)
LOG_FILE = "export.log"

VARIANTS = ("plain", "flip")
FORMATS = ("onnx", "torchscript", "weights")


class FinestDisparity(nn.Module):
    """The exported graph: image (B, 3, H, W) in [0, 1] -> finest disparity (B, 1, H, W), fraction of width."""

    def __init__(self, depth_net: nn.Module) -> None:
        super().__init__()
        self.depth_net = depth_net

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.depth_net(image)[0]


def _variant_module(module: Any, variant: str) -> nn.Module:
    # superdepth.networks pulls in kornia (~0.3 s): kept off the start-up of superdepth-export
    from superdepth.networks.flip import FlipAugmentation

    dispnet = module.depth_net.depth_net  # SuperDepthModule always wraps DispNet in FlipAugmentation
    net = dispnet if variant == "plain" else FlipAugmentation(dispnet, enabled=True)
    return FinestDisparity(net).eval()


def _max_errors(got: torch.Tensor, want: torch.Tensor) -> dict[str, float]:
    diff = (got.float() - want.float()).abs()
    return {"max_abs": float(diff.max()), "max_rel": float((diff / want.abs().clamp_min(1e-6)).max())}


def check_exported_output(
    name: str, got: torch.Tensor, want: torch.Tensor, atol: float, rtol: float
) -> dict[str, float]:
    """The max abs / rel errors of an exported model's output ``got`` against PyTorch's ``want``; a RuntimeError
    naming ``name`` (the file or graph) where they differ beyond ``atol`` / ``rtol`` (``torch.allclose``)."""
    errors = _max_errors(got, want)
    if not torch.allclose(got.float(), want.float(), atol=atol, rtol=rtol):
        raise RuntimeError(
            f"{name}: exported output differs from PyTorch beyond atol={atol}, rtol={rtol} "
            f"(max abs {errors['max_abs']:.3g}, max rel {errors['max_rel']:.3g})"
        )
    return errors


def _keep_if_close(path: Path, got: torch.Tensor, want: torch.Tensor, atol: float, rtol: float) -> dict[str, float]:
    """:func:`check_exported_output` of the file at ``path``, which is removed when it fails: no file is left
    beside the checked ones that was not checked."""
    try:
        return check_exported_output(str(path), got, want, atol, rtol)
    except RuntimeError:
        path.unlink(missing_ok=True)
        raise


def _checked_settings(cfg: DictConfig) -> DictConfig:
    """``cfg`` with ``variants`` / ``formats`` as lists (a single name given without brackets is a list of one),
    every setting refused by key (:class:`ConfigError`) before anything is loaded or written."""
    cfg = cfg.copy()
    for key, allowed in (("variants", VARIANTS), ("formats", FORMATS)):
        value = cfg[key]
        names = [value] if isinstance(value, str) else list(value)
        if not names:
            raise ConfigError(f"{key}=[]: at least one of {list(allowed)}")
        unknown = [v for v in names if v not in allowed]
        if unknown:
            raise ConfigError(f"{key}={names}: unknown {unknown}; choose from {list(allowed)}")
        cfg[key] = names
    batches = cfg.check_batches
    if isinstance(batches, bool) or not isinstance(batches, int) or batches < 1:
        raise ConfigError(f"check_batches={batches}: an integer >= 1 (random images each file is checked on)")
    # The range of torch's TorchScript-based ONNX exporter (torch.onnx's ONNX_MIN_OPSET and its own maximum).
    if isinstance(cfg.opset, bool) or not isinstance(cfg.opset, int) or not 7 <= cfg.opset <= 20:
        raise ConfigError(f"opset={cfg.opset}: an integer from 7 to 20 (the legacy ONNX exporter's opsets)")
    for key in ("atol", "rtol", "half_atol", "half_rtol"):
        value = cfg[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ConfigError(f"{key}={value}: a finite number >= 0 (the check's tolerance)")
    return cfg


def export(cfg: DictConfig) -> dict[str, Any]:
    """Export every configured variant and format; returns what is written to ``export.json``."""
    cfg = _checked_settings(cfg)
    if "onnx" in cfg.formats:  # before anything is loaded or written
        require("onnx", "export", "formats=[onnx]")
        require("onnxruntime", "export", "formats=[onnx]")
    check_output_dir(cfg.output_dir)
    module, run_cfg = load_model(cfg.checkpoint)
    height = int(cfg.height if cfg.height is not None else run_cfg.resolution.height)
    width = int(cfg.width if cfg.width is not None else run_cfg.resolution.width)
    check_resolution(width, height, where="export height/width")
    output_dir = create_output_dir(cfg.output_dir)
    generator = torch.Generator().manual_seed(0)
    example = torch.rand(1, 3, height, width, generator=generator)
    probes = torch.rand(int(cfg.check_batches), 3, height, width, generator=generator)
    # What superdepth-predict / -eval / superdepth.load compute (post_process off): a model trained with the
    # flip-augmentation layer blends in every forward pass, so only the flip graph reproduces it.
    matches_prediction = "flip" if module.depth_net.enabled else "plain"
    log.info(
        "superdepth_%s.* computes what superdepth-predict and superdepth-eval compute for this model%s",
        matches_prediction,
        " (trained with flip augmentation)" if module.depth_net.enabled else " (post_process=true: superdepth_flip)",
    )
    report: dict[str, Any] = {
        "checkpoint": str(cfg.checkpoint),
        "matches_prediction": matches_prediction,
        "height": height,
        "width": width,
        "atol": float(cfg.atol),
        "rtol": float(cfg.rtol),
        "files": {},
    }
    if "weights" in cfg.formats:
        _export_weights(cfg, module, run_cfg, probes, output_dir, report)
    if not {"onnx", "torchscript"} & set(cfg.formats):
        (output_dir / "export.json").write_text(json.dumps(report, indent=2) + "\n")
        return report
    with warnings.catch_warnings():
        # Tracing fixes the input size; the shape checks it warns about are constant for that size.
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        _export_variants(cfg, module, example, probes, output_dir, report)
    (output_dir / "export.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def _export_weights(
    cfg: DictConfig, module: Any, run_cfg: DictConfig, probes: torch.Tensor, output_dir: Path, report: dict[str, Any]
) -> None:
    half = bool(cfg.half)
    path = write_weights(module, run_cfg, output_dir / "superdepth.safetensors", half=half)
    reloaded, _ = read_weights(path)
    with torch.no_grad():
        expected, got = module.predict_disparity(probes), reloaded.predict_disparity(probes)
    atol, rtol = (float(cfg.half_atol), float(cfg.half_rtol)) if half else (report["atol"], report["rtol"])
    report["files"][str(path)] = {
        **_keep_if_close(path, got, expected, atol, rtol),
        "bytes": path.stat().st_size,
    }
    log.info("wrote %s (%.1f MB%s)", path, path.stat().st_size / 1e6, ", float16" if half else "")


def _export_variants(
    cfg: DictConfig, module: Any, example: torch.Tensor, probes: torch.Tensor, output_dir: Path, report: dict[str, Any]
) -> None:
    atol, rtol = report["atol"], report["rtol"]
    for variant in cfg.variants:
        net = _variant_module(module, variant)
        with torch.no_grad():
            expected = net(probes)
        if "onnx" in cfg.formats:
            onnxruntime = require("onnxruntime", "export", "formats=[onnx]")  # checked up front: imported here

            path = output_dir / f"superdepth_{variant}.onnx"
            # The legacy (TorchScript-based) exporter: the dynamo exporter needs onnxscript, not a dependency.
            torch.onnx.export(
                net,
                (example,),
                str(path),
                dynamo=False,
                opset_version=int(cfg.opset),
                input_names=["image"],
                output_names=["disparity"],
                dynamic_axes={"image": {0: "batch"}, "disparity": {0: "batch"}},
            )
            session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
            got = torch.from_numpy(session.run(None, {"image": probes.numpy()})[0])
            report["files"][str(path)] = _keep_if_close(path, got, expected, atol, rtol)
        if "torchscript" in cfg.formats:
            path = output_dir / f"superdepth_{variant}.pt"
            with torch.no_grad():
                traced = torch.jit.trace(net, (example,), check_trace=False)
            traced.save(str(path))
            with torch.no_grad():
                got = torch.jit.load(str(path), map_location="cpu")(probes)
            report["files"][str(path)] = _keep_if_close(path, got, expected, atol, rtol)
        log.info("exported %s variant", variant)


if __name__ == "__main__":
    # `python -m superdepth.export` stays the documented alias of the console script, whose command line lives in
    # superdepth.cli.export (run by name: that module imports this one).
    runpy.run_module("superdepth.cli.export", run_name="__main__", alter_sys=True)
