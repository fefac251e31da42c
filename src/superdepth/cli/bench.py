"""``superdepth-bench`` (and ``python -m superdepth.bench``, ``make bench``): the command line of the benchmark in
:mod:`superdepth.bench`: one subprocess per setting, a table of the results.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from rich.progress import track

from superdepth.bench import UPSAMPLERS, machine_description, markdown, measure

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="superdepth-bench",
        description="Training and inference throughput and memory per up-sampler, resolution, precision and memory "
        "format (superdepth.bench).",
    )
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
            [sys.executable, "-m", "superdepth.cli.bench", "--one", json.dumps(setting)], capture_output=True, text=True
        )
        if result.returncode != 0:
            print(f"setting {setting} failed:\n{result.stderr[-2000:]}", file=sys.stderr)
            continue
        rows.append(json.loads(result.stdout.strip().splitlines()[-1]))
    # A smoke run (a few steps, one setting) never replaces the published tables of results/.
    out = Path(args.out if args.out is not None else ("results" if args.publish else "runs/bench"))
    out.mkdir(parents=True, exist_ok=True)
    machine = machine_description(device)
    (out / "bench.json").write_text(json.dumps({"machine": machine, "rows": rows}, indent=2) + "\n")
    table = markdown(rows, machine)
    (out / "bench.md").write_text(table)
    print(table)
    return 0 if len(rows) == len(settings) else 1


if __name__ == "__main__":
    sys.exit(main())
