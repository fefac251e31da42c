"""``superdepth-bench`` (and ``python -m superdepth.bench``, ``make bench``): the command line of the benchmark in
:mod:`superdepth.bench`: one subprocess per setting and one for the machine's peak, a table of the results.

Two sub-commands, given first: ``profile`` (:mod:`superdepth.profiling`, ``make bench-profile``) and
``time-to-accuracy`` (:mod:`superdepth.time_to_accuracy`, ``make time-to-accuracy``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
from pathlib import Path

from rich.progress import track

from superdepth.bench import (
    PEAK_CONV_SHAPE,
    PEAK_MATMUL_SIZE,
    UPSAMPLERS,
    machine_description,
    markdown,
    measure,
    peak,
    peak_fraction,
)
from superdepth.extras import require

__all__ = ["SUBCOMMANDS", "main"]

SUBCOMMANDS = ("profile", "time-to-accuracy")

# The on/off settings a run crosses, by bench.measure's keyword (the flag is its dashed form): default values, help.
SWITCHES = {
    "channels_last": (["off", "on"], "channels_last memory format of the net and its inputs; 'off on': both"),
    "compile": (["off"], "torch.compile the net and loss (as model.compile=true); 'off on' measures both"),
    "checkpoint_encoder": (
        ["off"],
        "DispNet's encoder activation checkpointing (model.depth_net.checkpoint_encoder); 'off on' measures both",
    ),
    "checkpoint_disparity_branches": (
        ["off"],
        "DispNet's disparity-branch activation checkpointing (model.depth_net.checkpoint_disparity_branches)",
    ),
    "recompute_photometric": (
        ["off"],
        "the loss recomputes its photometric maps in backward (model.stereo_loss.recompute_photometric)",
    ),
    "host_malloc": (["on"], "glibc malloc as training sets it (host_malloc of conf/train.yaml); 'off on': both"),
}


def _switch(parser: argparse.ArgumentParser, key: str, default: list[str], help_text: str) -> None:
    """An on/off setting that takes one or both values (``--compile off on`` measures both)."""
    flag = "--" + key.replace("_", "-")
    parser.add_argument(flag, dest=key, nargs="+", default=list(default), choices=["off", "on"], help=help_text)


def _shape(text: str) -> tuple[int, int, int, int]:
    try:
        values = tuple(int(v) for v in text.lower().split("x"))
    except ValueError:
        values = ()
    if len(values) != 4 or min(values) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not BxCxHxW (four positive integers)")
    return values  # type: ignore[return-value]


def _run_one(flag: str, payload: dict) -> tuple[dict | None, str]:
    """``python -m superdepth.cli.bench <flag> <payload>`` in a fresh process: its JSON answer, or its stderr."""
    result = subprocess.run(
        [sys.executable, "-m", "superdepth.cli.bench", flag, json.dumps(payload)], capture_output=True, text=True
    )
    if result.returncode != 0:
        return None, result.stderr[-2000:]
    return json.loads(result.stdout.strip().splitlines()[-1]), ""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "profile":
        # The profiler's command line is its module's; imported only when asked for.
        from superdepth.profiling import main as profile_main

        return profile_main(argv[1:])
    if argv and argv[0] == "time-to-accuracy":
        # The training driver's command line is its module's; imported only when asked for.
        from superdepth.time_to_accuracy import main as time_to_accuracy_main

        return time_to_accuracy_main(argv[1:])
    parser = argparse.ArgumentParser(
        prog="superdepth-bench",
        description="Training and inference throughput and memory per up-sampler, resolution, precision and memory "
        "format, beside the machine's matmul and convolution peak (superdepth.bench). Sub-commands, given first: "
        "'profile' (torch.profiler summary of one setting), 'time-to-accuracy' (train experiment=quick, wall time "
        "to a val/abs_rel threshold); each has its own --help.",
    )
    parser.add_argument("--resolutions", nargs="+", default=["512x192", "1024x384"])
    parser.add_argument("--upsamplers", nargs="+", default=list(UPSAMPLERS), choices=UPSAMPLERS)
    parser.add_argument("--precisions", nargs="+", default=["32-true", "bf16-mixed"], choices=["32-true", "bf16-mixed"])
    for key, (default, help_text) in SWITCHES.items():
        _switch(parser, key, default, help_text)
    parser.add_argument(
        "--onnx",
        action="store_true",
        help="also time the network exported to ONNX under onnxruntime (CPU; needs superdepth[export])",
    )
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument(
        "--width-multiplier", type=float, default=1.0, help="DispNet's channel scale (default 1: the paper's network)"
    )
    parser.add_argument(
        "--peak-matmul-size", type=int, default=PEAK_MATMUL_SIZE, help=f"N of the NxN peak matmuls ({PEAK_MATMUL_SIZE})"
    )
    parser.add_argument(
        "--peak-conv-shape",
        type=_shape,
        default=PEAK_CONV_SHAPE,
        help="BxCxHxW of the peak 3x3 convolution C->C (default {}x{}x{}x{})".format(*PEAK_CONV_SHAPE),
    )
    parser.add_argument("--peak-reps", type=int, default=5, help="timed calls of each peak measurement (median)")
    parser.add_argument("--no-peak", action="store_true", help="skip the peak measurements (no %% of peak column)")
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when available)")
    parser.add_argument("--out", default=None, help="output folder (default: runs/bench, or results with --publish)")
    parser.add_argument(
        "--publish",
        action="store_true",
        help="write results/bench.{json,md}, replacing the published tables (make bench adds it when given no ARGS)",
    )
    parser.add_argument("--one", help=argparse.SUPPRESS)  # internal: run one setting, print JSON
    parser.add_argument("--peak", help=argparse.SUPPRESS)  # internal: measure the peak, print JSON
    args = parser.parse_args(argv)

    import torch  # after parse_args: --help and argument errors do not wait for torch (~1.2 s)

    if args.onnx:  # before any setting runs: one clear message instead of one failure per setting
        require("onnx", "export", "superdepth-bench --onnx")
        require("onnxruntime", "export", "superdepth-bench --onnx")

    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    if args.one:
        print(json.dumps(measure(**json.loads(args.one))))
        return 0
    if args.peak:
        print(json.dumps(peak(**json.loads(args.peak))))
        return 0

    settings = []
    for resolution in args.resolutions:
        try:
            width, height = (int(v) for v in resolution.lower().split("x"))
        except ValueError:
            parser.error(f"--resolutions: {resolution!r} is not WIDTHxHEIGHT")
        for upsampler in args.upsamplers:
            for precision in args.precisions:
                for values in itertools.product(*(getattr(args, key) for key in SWITCHES)):
                    switches = {key: value == "on" for key, value in zip(SWITCHES, values, strict=True)}
                    settings.append(
                        dict(
                            **switches,
                            onnx=args.onnx,
                            upsampler=upsampler,
                            width=width,
                            height=height,
                            batch=args.batch,
                            precision=precision,
                            steps=args.steps,
                            warmup=args.warmup,
                            device=device,
                            width_multiplier=args.width_multiplier,
                        )
                    )

    failed = 0
    peaks = None
    if not args.no_peak:
        peaks, error = _run_one(
            "--peak",
            dict(
                device=device,
                matmul_size=args.peak_matmul_size,
                conv_shape=list(args.peak_conv_shape),
                reps=args.peak_reps,
                warmup=max(1, min(args.warmup, 2)),
            ),
        )
        if peaks is None:
            print(f"the peak measurement failed:\n{error}", file=sys.stderr)
            failed += 1
    rows = []
    for setting in track(settings, description="benchmarking"):
        row, error = _run_one("--one", setting)
        if row is None:
            print(f"setting {setting} failed:\n{error}", file=sys.stderr)
            failed += 1
            continue
        fraction = peak_fraction(row, peaks)
        rows.append({**row, "bf16_conv_peak_fraction": fraction})
    # A smoke run (a few steps, one setting) never replaces the published tables of results/.
    out = Path(args.out if args.out is not None else ("results" if args.publish else "runs/bench"))
    out.mkdir(parents=True, exist_ok=True)
    machine = machine_description(device)
    (out / "bench.json").write_text(json.dumps({"machine": machine, "peak": peaks, "rows": rows}, indent=2) + "\n")
    table = markdown(rows, machine, peaks)
    (out / "bench.md").write_text(table)
    print(table)
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
