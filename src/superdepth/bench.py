"""Training and inference throughput per up-sampler, resolution, precision and memory format (`make bench`).

``python -m superdepth.bench [--resolutions 512x192 1024x384] [--upsamplers ...] [--batch 4] [--steps 5]``

Every setting runs in its own process, so peak memory is that setting's alone: on CUDA
``torch.cuda.max_memory_allocated``, on CPU the peak resident set size (which includes the interpreter and
libraries, about 0.4 GB) of the timed steps, the compiler's memory of a compiled setting left out
(:func:`reset_peak_memory`); the process's whole-life peak is ``process_peak_memory_gb`` in the JSON. Times are
medians over ``--steps`` after ``--warmup`` steps; on CUDA they are measured with CUDA events. A training step is
DispNet forward + StereoLoss + backward + fused Adam on random images; inference is a no-grad forward of one batch,
reported per image. Results go to ``runs/bench/bench.json`` and a markdown table (``bench.md``), or with
``--publish`` to ``results/`` (which ``make bench`` without ``ARGS`` does). This is a benchmark, not a test.

Beside the settings, the same invocation measures the machine's peak (:func:`peak`, in a process of its own):
a bf16 and an fp32 4096x4096 matmul and a bf16 channels_last 3x3 convolution 128 -> 128 on (4, 128, 96, 256),
as GFLOP/s. Each setting's training step is counted once with ``torch.utils.flop_counter.FlopCounterMode``
(forward and backward; convolutions and the total), which gives the achieved GFLOP/s of the step and its
fraction of the bf16 convolution peak (issue 17's target: 50 %).

:func:`build_step` is the one place where the network, the loss, the optimiser and the inputs of a setting are
made; :func:`measure`, :func:`superdepth.profiling.profile_step` and the FLOP count all run the step it returns.
"""

from __future__ import annotations

import contextlib
import resource
import runpy
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from omegaconf import OmegaConf

from superdepth.extras import require
from superdepth.host import cpu_model
from superdepth.host_malloc import tune_from_config

__all__ = [
    "PEAK_CONV_SHAPE",
    "PEAK_MATMUL_SIZE",
    "UPSAMPLERS",
    "TrainStep",
    "build_step",
    "conv_flops",
    "count_flops",
    "machine_description",
    "markdown",
    "measure",
    "onnx_latency",
    "peak",
    "peak_memory_gb",
    "peak_fraction",
    "reset_peak_memory",
    "timer",
]

UPSAMPLERS = ("resize_conv", "deconv", "subpixel", "bilinear")
PEAK_MATMUL_SIZE = 4096
PEAK_CONV_SHAPE = (4, 128, 96, 256)  # (B, C, H, W): a DispNet decoder level's size at 1024x384, 128 channels
_GIGA = 1e9


def _sync(device: str) -> None:
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    if device == "cuda":
        torch.cuda.synchronize()


def timer(device: str) -> Callable[[Callable[[], Any]], float]:
    """``timed(fn)``: the seconds one call of ``fn`` takes; on CUDA between two CUDA events around it (the
    device's time, the launch queue drained first), elsewhere by ``time.perf_counter``."""
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    def timed(fn: Callable[[], Any]) -> float:
        if device == "cuda":
            torch.cuda.synchronize()
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            fn()
            end.record()
            torch.cuda.synchronize()
            return start.elapsed_time(end) / 1000.0
        begin = time.perf_counter()
        fn()
        return time.perf_counter() - begin

    return timed


def _median_time(fn: Callable[[], Any], device: str, reps: int, warmup: int) -> float:
    timed = timer(device)
    return statistics.median([timed(fn) for _ in range(warmup + reps)][warmup:])


@dataclass
class TrainStep:
    """One setting's training step on fixed random images: ``step()`` is zero_grad, forward + loss, backward,
    optimiser step; ``infer()`` a no-grad forward. ``annotate=True`` marks the phases for the profiler
    (``bench::forward``, ``bench::backward``, ``bench::optimizer``)."""

    net: Any
    loss_fn: Any
    optimizer: Any
    images: Any
    source: Any
    autocast: Any
    device: str

    def step(self, annotate: bool = False) -> None:
        # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
        import torch

        def phase(name: str) -> contextlib.AbstractContextManager:
            return torch.profiler.record_function(f"bench::{name}") if annotate else contextlib.nullcontext()

        with phase("optimizer"):
            self.optimizer.zero_grad(set_to_none=True)
        with phase("forward"), self.autocast:
            loss, _ = self.loss_fn(self.net(self.images), self.images, self.source)
        with phase("backward"):
            loss.backward()
        with phase("optimizer"):
            self.optimizer.step()

    def infer(self) -> None:
        # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
        import torch

        with torch.no_grad(), self.autocast:
            self.net(self.images)


def build_step(
    upsampler: str,
    width: int,
    height: int,
    batch: int,
    precision: str,
    channels_last: bool,
    device: str,
    width_multiplier: float = 1.0,
    compile: bool = False,
    checkpoint_encoder: bool = False,
    recompute_photometric: bool = False,
    checkpoint_disparity_branches: bool = False,
) -> TrainStep:
    """The network, loss, optimiser and inputs of one setting (seed 0): the one place they are built, so that a
    variant changes here and every measurement runs it. ``compile``: the net and the loss through
    ``torch.compile`` (:func:`superdepth.compilation.compile_modules`, as ``model.compile=true`` trains); a
    machine without a compiler refuses the setting instead of timing the eager step under a compiled label.
    ``checkpoint_encoder``: the encoder's activation checkpointing (``model.depth_net.checkpoint_encoder``);
    ``checkpoint_disparity_branches``: the disparity branches' (``model.depth_net.checkpoint_disparity_branches``);
    ``recompute_photometric``: the loss's (``model.stereo_loss.recompute_photometric``)."""
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    from superdepth.losses.objectives import StereoLoss  # imports torch: same reason
    from superdepth.networks.dispnet import DispNet  # imports torch: same reason

    torch.manual_seed(0)
    memory_format = torch.channels_last if channels_last else torch.contiguous_format
    net = DispNet(
        disp_upsampler=upsampler,
        width_multiplier=width_multiplier,
        checkpoint_encoder=checkpoint_encoder,
        checkpoint_disparity_branches=checkpoint_disparity_branches,
    ).to(device)
    net = net.to(memory_format=memory_format)
    loss_fn = StereoLoss(recompute_photometric=recompute_photometric)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-4, fused=True)
    images = torch.rand(batch, 3, height, width, device=device).contiguous(memory_format=memory_format)
    source = torch.rand(batch, 3, height, width, device=device)
    autocast = torch.autocast(device_type=device, dtype=torch.bfloat16, enabled=precision == "bf16-mixed")
    if compile:
        from superdepth.compilation import compile_modules  # imports torch: same reason

        compile_modules([net, loss_fn], device, key="--compile on", missing="raise")
    return TrainStep(net, loss_fn, optimizer, images, source, autocast, device)


def conv_flops(batch: int, in_channels: int, out_channels: int, kernel: int, height: int, width: int) -> int:
    """FLOPs of a dense 2-D convolution's forward (one multiply and one add per tap, no bias):
    ``2 * B * Cin * Cout * k * k * H_out * W_out``, the count of ``FlopCounterMode``."""
    return 2 * batch * in_channels * out_channels * kernel * kernel * height * width


def count_flops(fn: Callable[[], Any]) -> dict[str, Any]:
    """Run ``fn`` once under ``torch.utils.flop_counter.FlopCounterMode``: ``{"total", "convolution", "by_op"}``
    in FLOPs. The counter counts matrix products and convolutions (forward and backward), nothing elementwise."""
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    by_op = {str(op): int(n) for op, n in counter.get_flop_counts().get("Global", {}).items()}
    convolution = sum(n for op, n in by_op.items() if "conv" in op)
    return {"total": int(counter.get_total_flops()), "convolution": convolution, "by_op": by_op}


def peak(
    device: str,
    matmul_size: int = PEAK_MATMUL_SIZE,
    conv_shape: Sequence[int] = PEAK_CONV_SHAPE,
    reps: int = 5,
    warmup: int = 2,
) -> dict[str, dict[str, Any]]:
    """The machine's reference rates, median of ``reps`` calls after ``warmup``: ``matmul_bf16`` and
    ``matmul_fp32`` (``matmul_size`` square), ``conv_bf16_channels_last`` (3x3, stride 1, padding 1, C -> C on
    ``conv_shape`` = (B, C, H, W), forward, no bias). Each: ``what``, ``gflop`` (per call), ``seconds``,
    ``gflop_per_s``."""
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    torch.manual_seed(0)
    n = int(matmul_size)
    batch, channels, height, width = (int(v) for v in conv_shape)
    results: dict[str, dict[str, Any]] = {}

    def record(key: str, what: str, flops: int, fn: Callable[[], Any]) -> None:
        with torch.no_grad():
            seconds = _median_time(fn, device, reps, warmup)
        results[key] = {
            "what": what,
            "gflop": flops / _GIGA,
            "seconds": seconds,
            "gflop_per_s": flops / seconds / _GIGA,
        }

    for name, dtype in (("bf16", torch.bfloat16), ("fp32", torch.float32)):
        a = torch.randn(n, n, device=device, dtype=dtype)
        b = torch.randn(n, n, device=device, dtype=dtype)
        what = f"{name} {n}x{n} matmul"
        if dtype == torch.float32:  # "high" or "medium" would let it run in TF32 or bf16 on CUDA
            what += f" (float32_matmul_precision {torch.get_float32_matmul_precision()})"
        record(f"matmul_{name}", what, 2 * n**3, lambda a=a, b=b: a @ b)
        del a, b
    x = torch.randn(batch, channels, height, width, device=device, dtype=torch.bfloat16)
    x = x.contiguous(memory_format=torch.channels_last)
    weight = torch.randn(channels, channels, 3, 3, device=device, dtype=torch.bfloat16) / (3 * channels**0.5)
    weight = weight.contiguous(memory_format=torch.channels_last)
    record(
        "conv_bf16_channels_last",
        f"bf16 channels_last 3x3 conv {channels}->{channels} on ({batch}, {channels}, {height}, {width})",
        conv_flops(batch, channels, channels, 3, height, width),
        lambda: torch.nn.functional.conv2d(x, weight, padding=1),
    )
    return results


def peak_fraction(row: dict[str, Any], peaks: dict[str, dict[str, Any]] | None) -> float | None:
    """The achieved GFLOP/s of a row's training step over the bf16 convolution peak; ``None`` without either."""
    conv_peak = (peaks or {}).get("conv_bf16_channels_last", {}).get("gflop_per_s")
    achieved = row.get("train_gflop_per_s")
    if not conv_peak or achieved is None:
        return None
    return achieved / conv_peak


def measure(
    upsampler: str,
    width: int,
    height: int,
    batch: int,
    precision: str,
    channels_last: bool,
    steps: int,
    warmup: int,
    device: str,
    width_multiplier: float = 1.0,
    compile: bool = False,
    checkpoint_encoder: bool = False,
    recompute_photometric: bool = False,
    checkpoint_disparity_branches: bool = False,
    onnx: bool = False,
    host_malloc: bool = False,
) -> dict[str, Any]:
    """One setting, in this process: train and inference times, peak memory, the train step's FLOPs. With
    ``compile`` the first train and inference calls (which compile) are reported as ``compile_s`` and
    ``infer_compile_s`` and never timed as steps. ``onnx`` (CPU): also the latency of the same network exported
    to ONNX under onnxruntime (:func:`onnx_latency`), measured after the peak memory is read. ``host_malloc``:
    glibc's allocator set as training sets it (``host_malloc`` of ``conf/train.yaml``), before anything is built."""
    if host_malloc:
        _tune_host_malloc_as_training()
    setting = dict(
        upsampler=upsampler,
        width=width,
        height=height,
        batch=batch,
        precision=precision,
        channels_last=channels_last,
        device=device,
        width_multiplier=width_multiplier,
        checkpoint_encoder=checkpoint_encoder,
        recompute_photometric=recompute_photometric,
        checkpoint_disparity_branches=checkpoint_disparity_branches,
    )
    step = build_step(**setting, compile=compile)
    timed = timer(device)
    # The compile calls come first, train then inference, so that the peak read below is the steps' alone: the
    # compiler's own memory (graphs, generated code) is in the process peak only.
    compile_s = infer_compile_s = None
    if compile:
        step.net.train()
        compile_s = timed(step.step)
        step.net.eval()
        infer_compile_s = timed(step.infer)
    _sync(device)
    before_steps = peak_memory_gb(device)
    steps_only = reset_peak_memory(device)
    step.net.train()
    train_times = [timed(step.step) for _ in range(warmup + steps)][warmup:]
    step.net.eval()
    infer_times = [timed(step.infer) for _ in range(warmup + steps)][warmup:]
    _sync(device)
    peak_gb = peak_memory_gb(device)
    # Where the window could not be reset, the compiler's peak stays in it: then both are the process's.
    process_peak_gb = max(before_steps, peak_gb) if steps_only else peak_gb
    onnx_ms = onnx_latency(step.net, step.images, steps, warmup) if onnx and device == "cpu" else None
    # Counted after the timing and the memory reading: the counter's dispatch mode slows the step it counts.
    step.net.train()
    # A compiled setting is counted on its eager twin (the same operations): the counter's dispatch mode would make
    # the compiled modules trace and compile again.
    counted = step
    if compile:
        counted = build_step(**setting)
    flops = count_flops(counted.step)
    train_s = statistics.median(train_times)
    return {
        "upsampler": upsampler,
        "resolution": f"{width}x{height}",
        "batch": batch,
        "precision": precision,
        "channels_last": channels_last,
        "device": device,
        "width_multiplier": width_multiplier,
        "compile": compile,
        "checkpoint_encoder": checkpoint_encoder,
        "recompute_photometric": recompute_photometric,
        "checkpoint_disparity_branches": checkpoint_disparity_branches,
        "host_malloc": host_malloc,
        "compile_s": compile_s,
        "infer_compile_s": infer_compile_s,
        "train_images_per_s": batch / train_s,
        "train_step_s": train_s,
        "infer_ms_per_image": 1000.0 * statistics.median(infer_times) / batch,
        "onnx_ms_per_image": onnx_ms,
        "peak_memory_gb": peak_gb,
        "process_peak_memory_gb": process_peak_gb,
        "train_step_gflop": flops["total"] / _GIGA,
        "train_step_conv_gflop": flops["convolution"] / _GIGA,
        "train_gflop_per_s": flops["total"] / train_s / _GIGA,
        "train_step_flops_by_op": flops["by_op"],
    }


def _tune_host_malloc_as_training() -> None:
    from superdepth.config import CONF_DIR  # imports torch (~1.2 s), which `bench --help` does without

    tune_from_config(OmegaConf.load(CONF_DIR / "train.yaml").get("host_malloc"), key="conf/train.yaml: host_malloc")


def reset_peak_memory(device: str) -> bool:
    """Start a new peak-memory window: on CUDA the allocator's peak statistics; on Linux the process's resident
    high-water mark (``/proc/self/clear_refs``, kernel >= 4.0). False where the window cannot be reset."""
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    if device == "cuda":
        torch.cuda.reset_peak_memory_stats()
        return True
    try:
        with open("/proc/self/clear_refs", "w") as clear_refs:
            clear_refs.write("5")
    except OSError:
        return False
    return True


def peak_memory_gb(device: str) -> float:
    """Peak memory in GiB since the last :func:`reset_peak_memory` (else since the start): on CUDA the allocator's
    peak; on the CPU the process's resident high-water mark (``VmHWM``; ``ru_maxrss`` where /proc is missing,
    which the same reset also lowers on Linux)."""
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    if device == "cuda":
        return torch.cuda.max_memory_allocated() / 2**30
    try:
        with open("/proc/self/status") as status:
            lines = [line for line in status if line.startswith("VmHWM:")]
    except OSError:
        lines = []
    if lines:
        return int(lines[0].split()[1]) / 2**20  # "VmHWM:  1644 kB"
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # kB on Linux


def onnx_latency(net: Any, images: Any, steps: int, warmup: int) -> float:
    """Milliseconds per image of ``net``'s finest disparity exported to ONNX (float32, the legacy exporter and
    opset of ``superdepth-export``) and run by onnxruntime's CPU provider on ``images`` (B, 3, H, W): the median
    of ``steps`` calls after ``warmup``. A compiled ``net`` is exported through its original module; the
    weights are the same tensors. The exported graph's output is checked against ``net``'s in float32 first."""
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    from superdepth.config import CONF_DIR  # imports torch: same reason
    from superdepth.export import FinestDisparity, check_exported_output  # imports torch: same reason

    onnxruntime = require("onnxruntime", "export", "superdepth-bench --onnx")
    require("onnx", "export", "superdepth-bench --onnx")
    opset = int(OmegaConf.load(CONF_DIR / "export.yaml").opset)  # superdepth-export's, so both time one graph
    module = getattr(net, "_orig_mod", net)  # torch.compile(net) wraps; nn.Module.compile() compiles in place
    exported = FinestDisparity(module).eval()
    example = images[:1].float().contiguous()
    feed = {"image": images.float().contiguous().cpu().numpy()}
    with tempfile.TemporaryDirectory() as folder:
        path = f"{folder}/bench.onnx"
        with warnings.catch_warnings(), torch.no_grad():
            # Tracing fixes the input size; the shape checks it warns about are constant for that size.
            warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
            torch.onnx.export(
                exported,
                (example,),
                path,
                dynamo=False,
                opset_version=opset,
                input_names=["image"],
                output_names=["disparity"],
                dynamic_axes={"image": {0: "batch"}, "disparity": {0: "batch"}},
            )
        session = onnxruntime.InferenceSession(path, providers=["CPUExecutionProvider"])
        # The graph timed is the network's: checked once, as superdepth-export checks the files it writes.
        with torch.no_grad():
            expected = exported(images.float())
        check_exported_output(
            "bench ONNX graph", torch.from_numpy(session.run(None, feed)[0]), expected, atol=1e-4, rtol=1e-3
        )
        seconds = _median_time(lambda: session.run(None, feed), "cpu", steps, warmup)
    return 1000.0 * seconds / images.shape[0]


def machine_description(device: str) -> str:
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    if device == "cuda":
        return torch.cuda.get_device_name(0)
    return f"{cpu_model()}, {torch.get_num_threads()} threads"


def _number(value: Any, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def markdown(rows: list[dict[str, Any]], machine: str, peaks: dict[str, dict[str, Any]] | None = None) -> str:
    """The peak rates (when measured) and one table row per setting."""
    lines = [f"Machine: {machine}. Median of the timed steps after warm-up; one process per row.", ""]
    if peaks:
        lines += ["Peak in the same run (median after warm-up, its own process):", ""]
        lines += [
            f"- {p['what']}: {p['gflop_per_s']:.1f} GFLOP/s ({p['seconds'] * 1000:.2f} ms)" for p in peaks.values()
        ]
        lines += [
            "",
            "Train GFLOP: FlopCounterMode's count of one training step (forward + backward; convolutions and matrix "
            "products only). % of peak: the step's achieved GFLOP/s over the bf16 channels_last convolution's.",
            "",
        ]
    lines += [
        "| up-sampler | resolution | batch | precision | channels_last | train img/s | train step (s) "
        "| inference ms/img | onnxruntime ms/img | peak memory (GB) | train GFLOP (conv / total) | train GFLOP/s "
        "| % of bf16 conv peak |",
        "|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        fraction = peak_fraction(r, peaks)
        gflop = f"{r['train_step_conv_gflop']:.1f} / {r['train_step_gflop']:.1f}" if "train_step_gflop" in r else "-"
        upsampler = r["upsampler"] + (
            f" (width x{r['width_multiplier']:g})" if r.get("width_multiplier", 1) != 1 else ""
        )
        if r.get("checkpoint_encoder"):
            upsampler += ", encoder checkpointing"
        if r.get("checkpoint_disparity_branches"):
            upsampler += ", branch checkpointing"
        if r.get("recompute_photometric"):
            upsampler += ", photometric recomputed"
        if r.get("host_malloc"):
            upsampler += ", malloc tuned"
        if r.get("compile"):
            upsampler += f", compiled in {r['compile_s']:.0f} s"
        lines.append(
            f"| {upsampler} | {r['resolution']} | {r['batch']} | {r['precision']} | {r['channels_last']} "
            f"| {r['train_images_per_s']:.2f} | {r['train_step_s']:.3f} | {r['infer_ms_per_image']:.1f} "
            f"| {_number(r.get('onnx_ms_per_image'), '.1f')} "
            f"| {r['peak_memory_gb']:.2f} | {gflop} | {_number(r.get('train_gflop_per_s'), '.1f')} "
            f"| {_number(None if fraction is None else 100 * fraction, '.1f')} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    # `python -m superdepth.bench` stays the documented alias of `make bench`'s command, whose command line lives
    # in superdepth.cli.bench (run by name: that module imports this one).
    runpy.run_module("superdepth.cli.bench", run_name="__main__", alter_sys=True)
