"""``superdepth-export-gt``: export a KITTI split's ground-truth depth maps into one ``.npz``
(:func:`superdepth.data.kitti.export_gt.export_gt_depths`)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from superdepth.data.kitti.export_gt import export_gt_depths

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``superdepth-export-gt --root KITTI_RAW --split test_files.txt [--output gt_depths.npz]``."""
    parser = argparse.ArgumentParser(
        prog="superdepth-export-gt", description="Export a KITTI split's ground-truth depth maps to one .npz."
    )
    parser.add_argument("--root", required=True, help="KITTI raw root (holds the <date> folders)")
    parser.add_argument("--split", required=True, help="split file, '<date>/<drive>_sync <frame> <l|r>' per line")
    parser.add_argument("--output", help="output .npz (default: gt_depths.npz next to the split file)")
    parser.add_argument("--source", choices=("velodyne", "dense_png"), default="velodyne")
    parser.add_argument(
        "--camera-z", action="store_true", help="velodyne: camera z as depth instead of the standard velodyne x"
    )
    parser.add_argument("--dense-gt-root", help="KITTI depth-benchmark root (for --source dense_png)")
    parser.add_argument(
        "--format",
        choices=("superdepth", "monodepth2"),
        default="superdepth",
        dest="output_format",
        help="monodepth2: its pickled gt_depths.npz layout (an 'r' line still gets camera 3's ground truth, where "
        "monodepth2's exporter projects into camera 2)",
    )
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    output = Path(args.output) if args.output else Path(args.split).parent / "gt_depths.npz"
    try:
        written = export_gt_depths(
            args.root,
            args.split,
            output,
            source=args.source,
            vel_depth=not args.camera_z,
            dense_gt_root=args.dense_gt_root,
            output_format=args.output_format,
            progress=not args.quiet,
        )
    except (FileNotFoundError, ValueError, OSError) as error:
        print(f"superdepth-export-gt: {error}", file=sys.stderr)
        return 1
    print(written)
    return 0


if __name__ == "__main__":
    sys.exit(main())
