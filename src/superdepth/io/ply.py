"""Point clouds as binary PLY files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["write_ply"]


def write_ply(path: Path, depth: np.ndarray, colours: np.ndarray, focal_px: float) -> None:
    """Back-project a depth map (H, W) with a pinhole of focal ``focal_px`` centred on the image; binary PLY."""
    height, width = depth.shape
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    z = depth[valid]
    x = (u[valid] - (width - 1) / 2) * z / focal_px
    y = (v[valid] - (height - 1) / 2) * z / focal_px
    vertices = np.zeros(
        z.size, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    )
    vertices["x"], vertices["y"], vertices["z"] = x, y, z
    rgb = colours[valid]
    vertices["red"], vertices["green"], vertices["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {z.size}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(vertices.tobytes())
