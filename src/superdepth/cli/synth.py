"""superdepth-synth: render the synthetic KITTI-format world into a folder (``superdepth.data.synthetic``)."""

from __future__ import annotations

import argparse
import sys
import time

from superdepth.data.synthetic.world import (
    DEFAULT_DRIVES,
    DEFAULT_FRAMES,
    DEFAULT_HEIGHT,
    DEFAULT_ODOMETRY_DRIVES,
    DEFAULT_ODOMETRY_FRAMES,
    DEFAULT_WIDTH,
    WorldError,
    ensure_world,
)


def _positive(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="superdepth-synth",
        description="Render the procedural driving world into the KITTI raw and odometry layouts "
        "(stereo images, dense depth, lidar, poses, calibration, splits). Re-running on a finished "
        "world reuses it; on a half-written one completes it.",
    )
    parser.add_argument("--out", required=True, help="target folder (new, empty, or a world made by this tool)")
    parser.add_argument(
        "--drives", type=_positive(3), default=DEFAULT_DRIVES, help="depth drives (>= 3: train, val, test)"
    )
    parser.add_argument(
        "--frames", type=_positive(1), default=DEFAULT_FRAMES, help="frames per depth drive (~1 m apart)"
    )
    parser.add_argument("--width", type=_positive(16), default=DEFAULT_WIDTH, help="image width in pixels")
    parser.add_argument("--height", type=_positive(16), default=DEFAULT_HEIGHT, help="image height in pixels")
    parser.add_argument("--seed", type=_positive(0), default=0, help="world seed")
    parser.add_argument(
        "--odometry",
        action="store_true",
        help="also render long drives (--odometry-drives) for the odometry metric, after the depth "
        "drives: every one but the last also joins the train split, the last is held out",
    )
    parser.add_argument(
        "--odometry-drives",
        type=_positive(2),
        default=DEFAULT_ODOMETRY_DRIVES,
        help="number of long odometry drives with --odometry (>= 2: at least one in the train split "
        f"and the last held out as the odometry test sequence; default {DEFAULT_ODOMETRY_DRIVES})",
    )
    parser.add_argument(
        "--odometry-frames",
        type=_positive(2),
        default=DEFAULT_ODOMETRY_FRAMES,
        help="frames per long odometry drive (10 Hz, 0-1.5 m apart, with turns and stops; "
        f"the default {DEFAULT_ODOMETRY_FRAMES} gives > 1 km for seed 0)",
    )
    parser.add_argument(
        "--no-sensor-noise", action="store_true", help="noise-free images, equal exposure in both cameras"
    )
    parser.add_argument(
        "--workers",
        type=_positive(1),
        default=1,
        help="processes rendering in parallel (the output does not depend on it)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    start = time.perf_counter()
    try:
        root = ensure_world(
            args.out,
            drives=args.drives,
            frames=args.frames,
            width=args.width,
            height=args.height,
            seed=args.seed,
            progress=not args.no_progress,
            odometry=args.odometry,
            odometry_frames=args.odometry_frames,
            odometry_drives=args.odometry_drives,
            sensor_noise=not args.no_sensor_noise,
            workers=args.workers,
        )
    except (WorldError, ValueError, TypeError) as error:
        print(f"superdepth-synth: error: {error}", file=sys.stderr)
        return 2
    print(f"synthetic world ready in {root} ({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
