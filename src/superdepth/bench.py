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

import argparse
import json
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from rich.progress import track

__all__ = ["main", "measure"]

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


def _machine(device: str) -> str:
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m superdepth.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--resolutions", nargs="+", default=["512x192", "1024x384"])
    parser.add_argument("--upsamplers", nargs="+", default=list(UPSAMPLERS), choices=UPSAMPLERS)
    parser.add_argument("--precisions", nargs="+", default=["32-true", "bf16-mixed"], choices=["32-true", "bf16-mixed"])
    parser.add_argument("--channels-last", nargs="+", default=["off", "on"], choices=["off", "on"])
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when available)")
    parser.add_argument("--out", default=None, help="output folder (default: runs/bench, or results with --publish)")
    parser.add_argument(
        "--publish",
        action="store_true",
        help="write results/bench.{json,md}, replacing the published tables (make bench adds it when given no ARGS)",
    )
    parser.add_argument("--one", help=argparse.SUPPRESS)  # internal: run one setting, print JSON
    args = parser.parse_args(argv)

    import torch  # after parse_args: --help and argument errors do not wait for torch (~1.2 s)

    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    if args.one:
        print(json.dumps(measure(**json.loads(args.one))))
        return 0

    settings = []
    for resolution in args.resolutions:
        try:
            width, height = (int(v) for v in resolution.lower().split("x"))
        except ValueError:
            parser.error(f"--resolutions: {resolution!r} is not WIDTHxHEIGHT")
        for upsampler in args.upsamplers:
            for precision in args.precisions:
                for cl in args.channels_last:
                    settings.append(
                        dict(
                            upsampler=upsampler,
                            width=width,
                            height=height,
                            batch=args.batch,
                            precision=precision,
                            channels_last=cl == "on",
                            steps=args.steps,
                            warmup=args.warmup,
                            device=device,
                        )
                    )

    rows = []
    for setting in track(settings, description="benchmarking"):
        result = subprocess.run(
            [sys.executable, "-m", "superdepth.bench", "--one", json.dumps(setting)], capture_output=True, text=True
        )
        if result.returncode != 0:
            print(f"setting {setting} failed:\n{result.stderr[-2000:]}", file=sys.stderr)
            continue
        rows.append(json.loads(result.stdout.strip().splitlines()[-1]))
    # A smoke run (a few steps, one setting) never replaces the published tables of results/.
    out = Path(args.out if args.out is not None else ("results" if args.publish else "runs/bench"))
    out.mkdir(parents=True, exist_ok=True)
    machine = _machine(device)
    (out / "bench.json").write_text(json.dumps({"machine": machine, "rows": rows}, indent=2) + "\n")
    table = markdown(rows, machine)
    (out / "bench.md").write_text(table)
    print(table)
    return 0 if len(rows) == len(settings) else 1


if __name__ == "__main__":
    sys.exit(main())
