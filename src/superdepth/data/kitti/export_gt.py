"""``superdepth-export-gt``: a split's ground-truth depths into one compressed ``.npz``.

The file holds ``depth_00000``, ``depth_00001``, ... (one ``(H, W)`` float32 map per split line, metres at the raw
resolution, 0 = no measurement), ``lines`` (the split lines, for checking it matches a split) and ``source``.
Unlike monodepth2's ``gt_depths.npz`` (one pickled object array under ``data``) it loads without pickle, one
image at a time; ``--format monodepth2`` writes that layout instead for use with other tools.
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import numpy as np

from superdepth.data.kitti.gt_npz import KEY_FORMAT, count_gt_npz, read_gt_npz, read_gt_npz_item, split_line_text
from superdepth.data.kitti.raw import RawLayout
from superdepth.data.kitti.splits import check_files_exist, check_inside_root, read_split_file

__all__ = ["count_gt_npz", "export_gt_depths", "read_gt_npz", "read_gt_npz_item"]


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
        hint="See 'Using KITTI' (docs/kitti.md).",
    )
    depths = []
    for i, entry in enumerate(entries):
        depths.append(layout.gt_depth(entry.folder, entry.camera, entry.frame, source, vel_depth=vel_depth))
        if progress and ((i + 1) % 100 == 0 or i + 1 == len(entries)):
            print(f"exported {i + 1}/{len(entries)} ground-truth depth maps", file=sys.stderr)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    lines = np.array([split_line_text(e.folder, e.frame, e.side) for e in entries])
    if output_format == "monodepth2":
        data = np.empty(len(depths), dtype=object)
        data[:] = depths
        np.savez_compressed(output, data=data)
    else:
        arrays = {KEY_FORMAT.format(i): depth for i, depth in enumerate(depths)}
        np.savez_compressed(output, lines=lines, source=np.array(source), **arrays)
    return output


if __name__ == "__main__":
    # `python -m superdepth.data.kitti.export_gt` stays an alias of superdepth-export-gt (superdepth.cli.export_gt,
    # run by name: that module imports this one).
    runpy.run_module("superdepth.cli.export_gt", run_name="__main__", alter_sys=True)
