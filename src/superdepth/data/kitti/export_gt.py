"""``superdepth-export-gt``: a split's ground-truth depths into one compressed ``.npz``.

The file holds ``depth_00000``, ``depth_00001``, ... (one ``(H, W)`` float32 map per split line, metres at the raw
resolution, 0 = no measurement), ``lines`` (the split lines, for checking it matches a split) and ``source``.
Unlike monodepth2's ``gt_depths.npz`` (one pickled object array under ``data``) it loads without pickle, one
image at a time; ``--format monodepth2`` writes that layout instead for use with other tools.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from superdepth.data.kitti.gt_npz import KEY_FORMAT, count_gt_npz, read_gt_npz, read_gt_npz_item
from superdepth.data.kitti.raw import RawLayout
from superdepth.data.kitti.splits import check_files_exist, check_inside_root, read_split_file

__all__ = ["count_gt_npz", "export_gt_depths", "main", "read_gt_npz", "read_gt_npz_item"]


def export_gt_depths(
    root: str | Path,
    split_file: str | Path,
    output: str | Path,
    *,
    source: str = "velodyne",
    vel_depth: bool = True,
    dense_gt_root: str | Path | None = None,
    output_format: str = "superdepth",
    progress: bool = True,
) -> Path:
    """Export the ground truth of every line of a raw split to ``output``.

    Args:
        root: KITTI raw root.
        split_file: split in the common format; ``r`` lines export camera 3's ground truth.
        output: the ``.npz`` to write (parent folders are created).
        source: ``"velodyne"`` (KITTI raw devkit, Geiger et al., IJRR 2013) or ``"dense_png"`` (depth-benchmark PNGs).
        vel_depth: for ``"velodyne"``: velodyne x as depth (the standard Eigen export) or camera z.
        dense_gt_root: KITTI depth-benchmark root for ``"dense_png"``, if not inside the raw drives.
        output_format: ``"superdepth"`` (pickle-free, see module docstring) or ``"monodepth2"``.
        progress: print progress to stderr.

    Returns:
        the written path.
    """
    if source not in ("velodyne", "dense_png"):
        raise ValueError(f"source must be 'velodyne' or 'dense_png', got {source!r}")
    if output_format not in ("superdepth", "monodepth2"):
        raise ValueError(f"output_format must be 'superdepth' or 'monodepth2', got {output_format!r}")
    layout = RawLayout(root, dense_gt_root=dense_gt_root)
    entries = read_split_file(split_file, layout="raw")
    check_inside_root(entries, layout.root, lambda e: layout.folder_path(e.folder))
    check_files_exist(
        entries,
        lambda e: layout.calibration_files(e.folder) + layout.gt_files(e.folder, e.camera, e.frame, source),
        lambda e: layout.folder_path(e.folder),
        hint="See the README section 'Using KITTI'.",
    )
    depths = []
    for i, entry in enumerate(entries):
        depths.append(layout.gt_depth(entry.folder, entry.camera, entry.frame, source, vel_depth=vel_depth))
        if progress and ((i + 1) % 100 == 0 or i + 1 == len(entries)):
            print(f"exported {i + 1}/{len(entries)} ground-truth depth maps", file=sys.stderr)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    lines = np.array([f"{e.folder} {e.frame} {e.side}" for e in entries])
    if output_format == "monodepth2":
        data = np.empty(len(depths), dtype=object)
        data[:] = depths
        np.savez_compressed(output, data=data)
    else:
        arrays = {KEY_FORMAT.format(i): depth for i, depth in enumerate(depths)}
        np.savez_compressed(output, lines=lines, source=np.array(source), **arrays)
    return output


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
    parser.add_argument("--format", choices=("superdepth", "monodepth2"), default="superdepth", dest="output_format")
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
