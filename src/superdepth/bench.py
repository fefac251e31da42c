"""Training and inference throughput per up-sampler, resolution, precision and memory format (`make bench`).

``python -m superdepth.bench [--resolutions 512x192 1024x384] [--upsamplers ...] [--batch 4] [--steps 5]``

Every setting runs in its own process, so peak memory is that setting's alone: on CUDA
``torch.cuda.max_memory_allocated``, on CPU the process's peak resident set size (which includes the
interpreter and libraries, about 0.4 GB). Times are medians over ``--steps`` after ``--warmup`` steps; on CUDA
they are measured with CUDA events. A training step is DispNet forward + StereoLoss + backward + fused Adam
on random images; inference is a no-grad forward of one batch, reported per image. Results go to
``runs/bench/bench.json`` and a markdown table (``bench.md``), or with ``--publish`` to ``results/`` (which
``make bench`` without ``ARGS`` does). This is a benchmark, not a test.
"""

from __future__ import annotations

import platform
import resource
import runpy
import statistics
import time
from typing import Any

__all__ = ["UPSAMPLERS", "machine_description", "markdown", "measure"]

UPSAMPLERS = ("resize_conv", "deconv", "subpixel", "bilinear")


def _sync(device: str) -> None:
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    if device == "cuda":
        torch.cuda.synchronize()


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
) -> dict[str, Any]:
    """One setting, in this process."""
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    from superdepth.losses.objectives import StereoLoss  # imports torch: same reason
    from superdepth.networks.dispnet import DispNet  # imports torch: same reason

    torch.manual_seed(0)
    net = DispNet(disp_upsampler=upsampler).to(device)
    loss_fn = StereoLoss()
    memory_format = torch.channels_last if channels_last else torch.contiguous_format
    net = net.to(memory_format=memory_format)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-4, fused=True)
    images = torch.rand(batch, 3, height, width, device=device).contiguous(memory_format=memory_format)
    source = torch.rand(batch, 3, height, width, device=device)
    autocast = torch.autocast(device_type=device, dtype=torch.bfloat16, enabled=precision == "bf16-mixed")

    def timed(fn) -> float:
        if device == "cuda":
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            fn()
            end.record()
            torch.cuda.synchronize()
            return start.elapsed_time(end) / 1000.0
        begin = time.perf_counter()
        fn()
        return time.perf_counter() - begin

    def train_step() -> None:
        optimizer.zero_grad(set_to_none=True)
        with autocast:
            loss, _ = loss_fn(net(images), images, source)
        loss.backward()
        optimizer.step()

    def infer() -> None:
        with torch.no_grad(), autocast:
            net(images)

    if device == "cuda":
        torch.cuda.reset_peak_memory_stats()
    train_times = [timed(train_step) for _ in range(warmup + steps)][warmup:]
    net.eval()
    infer_times = [timed(infer) for _ in range(warmup + steps)][warmup:]
    _sync(device)
    if device == "cuda":
        peak_gb = torch.cuda.max_memory_allocated() / 2**30
    else:
        peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # kB on Linux
    train_s = statistics.median(train_times)
    return {
        "upsampler": upsampler,
        "resolution": f"{width}x{height}",
        "batch": batch,
        "precision": precision,
        "channels_last": channels_last,
        "device": device,
        "train_images_per_s": batch / train_s,
        "train_step_s": train_s,
        "infer_ms_per_image": 1000.0 * statistics.median(infer_times) / batch,
        "peak_memory_gb": peak_gb,
    }


def machine_description(device: str) -> str:
    # torch costs ~1.2 s at start-up; `bench --help` and argument errors need none of it
    import torch

    if device == "cuda":
        return torch.cuda.get_device_name(0)
    return f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} threads"


def markdown(rows: list[dict[str, Any]], machine: str) -> str:
    lines = [
        f"Machine: {machine}. Median of the timed steps after warm-up; one process per row.",
        "",
        "| up-sampler | resolution | batch | precision | channels_last | train img/s | train step (s) "
        "| inference ms/img | peak memory (GB) |",
        "|---|---|---:|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['upsampler']} | {r['resolution']} | {r['batch']} | {r['precision']} | {r['channels_last']} "
            f"| {r['train_images_per_s']:.2f} | {r['train_step_s']:.3f} | {r['infer_ms_per_image']:.1f} "
            f"| {r['peak_memory_gb']:.2f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    # `python -m superdepth.bench` stays the documented alias of `make bench`'s command, whose command line lives
    # in superdepth.cli.bench (run by name: that module imports this one).
    runpy.run_module("superdepth.cli.bench", run_name="__main__", alter_sys=True)
